# TeleHand firmware for the Arduino Mega 2560, built against Debian's Arduino AVR
# core (cmake/arduino_avr_core.cmake). Part of the TILDE_TARGET=avr tree:
#   cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake
#   ninja -C build/avr telehand        # -> build/avr/firmware/telehand_mega/telehand.{elf,hex}
include(${CMAKE_SOURCE_DIR}/cmake/arduino_avr_core.cmake)

tilde_arduino_sketch(telehand main.cpp adc_sampler.cpp uart.cpp ${TILDE_COMMON_SOURCES})
target_include_directories(telehand PRIVATE ${TILDE_COMMON_INCLUDE})
# Warnings, -O2, LTO and uart.cpp's exception: firmware/build_flags.json, as PlatformIO
# builds it (their -O2 comes after the toolchain's -Os, so it wins).
tilde_board_flags(telehand telehand)

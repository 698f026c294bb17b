# TeleHand firmware for the Arduino Mega 2560, built against Debian's Arduino AVR
# core (cmake/arduino_avr_core.cmake). Part of the TILDE_TARGET=avr tree:
#   cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake
#   ninja -C build/avr telehand        # -> build/avr/firmware/telehand_mega/telehand.{elf,hex}
include(${CMAKE_SOURCE_DIR}/cmake/arduino_avr_core.cmake)

tilde_arduino_sketch(telehand main.cpp adc_sampler.cpp uart.cpp ${TILDE_COMMON_SOURCES})
target_include_directories(telehand PRIVATE ${TILDE_COMMON_INCLUDE})
# The hand-written transmit interrupts take symbol addresses as "i" operands, which
# GCC 5's LTO pass cannot resolve; this one file is compiled without LTO.
set_source_files_properties(uart.cpp PROPERTIES COMPILE_OPTIONS -fno-lto)
# Speed over size: flash is 256 KB, and at 1 Mbaud x 2 ports the CPU is the limit.
# (-O2 after the toolchain's -Os wins; platformio.ini does the same for users.)
target_compile_options(telehand PRIVATE -O2)
target_link_options(telehand PRIVATE -O2)

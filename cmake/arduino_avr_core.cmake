# Debian's Arduino AVR core (package arduino-core-avr) as a static library, plus
# tilde_arduino_sketch() to link a sketch against it. Used with cmake/avr-gcc.cmake.
#
#   include(cmake/arduino_avr_core.cmake)       # defines target arduino_core_mega
#   tilde_arduino_sketch(telehand main.cpp)     # -> telehand.elf (+ .hex, size check)
#
# Flags follow the core's platform.txt (recipe.{c,cpp,S}.o.pattern): -Os -flto
# -ffunction-sections -fdata-sections, C gnu11, C++ gnu++11 -fpermissive
# -fno-exceptions -fno-threadsafe-statics, -DARDUINO=<ide version>
# -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR; link with -flto -fuse-linker-plugin.
# The core is compiled with the compiler's default warnings and no -Werror:
# it is not our code. Its headers are SYSTEM includes for sketches, so our
# TILDE_WARNINGS (-Wconversion...) apply to sketch code only.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/avr_firmware.cmake)

set(TILDE_ARDUINO_AVR_DIR /usr/share/arduino/hardware/arduino/avr
    CACHE PATH "Arduino AVR platform folder (holds cores/arduino, variants/, platform.txt)")
set(TILDE_ARDUINO_IDE_VERSION 10807 CACHE STRING "Value of -DARDUINO (runtime.ide.version)")
set(TILDE_ARDUINO_VARIANT mega CACHE STRING "Arduino variant folder")
set(TILDE_ARDUINO_BOARD AVR_MEGA2560 CACHE STRING "ARDUINO_<board> define")

set(_core_dir ${TILDE_ARDUINO_AVR_DIR}/cores/arduino)
set(_variant_dir ${TILDE_ARDUINO_AVR_DIR}/variants/${TILDE_ARDUINO_VARIANT})
if(NOT EXISTS ${_core_dir}/Arduino.h OR NOT EXISTS ${_variant_dir}/pins_arduino.h)
  message(FATAL_ERROR "Arduino AVR core not found under ${TILDE_ARDUINO_AVR_DIR} "
                      "(apt-get install arduino-core-avr, or set TILDE_ARDUINO_AVR_DIR)")
endif()

enable_language(ASM)
file(GLOB _core_sources CONFIGURE_DEPENDS
  ${_core_dir}/*.c ${_core_dir}/*.cpp ${_core_dir}/*.S)

add_library(arduino_core_mega STATIC ${_core_sources})
set_target_properties(arduino_core_mega PROPERTIES
  C_STANDARD 11 C_EXTENSIONS ON
  CXX_STANDARD 11 CXX_EXTENSIONS ON)
target_include_directories(arduino_core_mega PUBLIC ${_core_dir} ${_variant_dir})
target_compile_definitions(arduino_core_mega PUBLIC
  ARDUINO=${TILDE_ARDUINO_IDE_VERSION}
  ARDUINO_${TILDE_ARDUINO_BOARD}
  ARDUINO_ARCH_AVR)
target_compile_options(arduino_core_mega PRIVATE
  -flto
  $<$<COMPILE_LANGUAGE:C>:-fno-fat-lto-objects>
  $<$<COMPILE_LANGUAGE:CXX>:-fpermissive -Wno-error=narrowing>
  $<$<COMPILE_LANGUAGE:ASM>:-x assembler-with-cpp>)
# The core's LTO objects are only optimised at the final link: sketches must link
# with the LTO plugin too.
target_link_options(arduino_core_mega INTERFACE -flto -fuse-linker-plugin)

# tilde_arduino_sketch(<name> <sources>...): <name>.elf linked against the core, with
# the flash/RAM check. The sketch's own flags come from tilde_board_flags (build_flags.cmake).
function(tilde_arduino_sketch name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE arduino_core_mega)
  tilde_avr_image(${name})
endfunction()

# One CMake tree for every target. Pick the target with a toolchain file:
#   native (default)                      unit tests (doctest), host helper, simavr tools
#   -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake     ATmega2560 test image (runs in simavr)
#   -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake  Cortex-M0 test image (runs in qemu)
cmake_minimum_required(VERSION 3.20)
project(tilde C CXX)

include(cmake/sources.cmake)
# Warnings, the C++ dialect and each board's flags: firmware/build_flags.json, shared with PlatformIO.
include(cmake/build_flags.cmake)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS ${TILDE_CXX_EXTENSIONS})
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT DEFINED TILDE_TARGET)
  set(TILDE_TARGET native)
endif()

if(TILDE_TARGET STREQUAL "avr")
  add_subdirectory(firmware/test/targets/avr)
  add_subdirectory(firmware/telehand_mega)
elseif(TILDE_TARGET STREQUAL "m0")
  add_subdirectory(firmware/test/targets/m0)
else()
  enable_testing()
  # The chip models and the SIL tests link tilde_common (defined in firmware/test/native;
  # CMake resolves target names when it generates, so the order of the two is free).
  add_subdirectory(firmware/sim/models)
  # What both virtual boards share (C), and the virtual DeltaHand: host code only, so
  # outside the simavr check in firmware/sim.
  add_subdirectory(firmware/sim/common)
  add_subdirectory(firmware/sim/deltahand)
  add_subdirectory(firmware/test/native)
  # The Feather board layer on fakes of the SAMD core (needs tilde_sim_models).
  add_subdirectory(firmware/test/feather)
  if(EXISTS ${CMAKE_SOURCE_DIR}/firmware/sim/CMakeLists.txt)
    add_subdirectory(firmware/sim)
  endif()
endif()

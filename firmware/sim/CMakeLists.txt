# Native tools around simavr (built by the top-level native tree).
#   avr_test_runner [--timeout-s S] firmware.elf   runs an AVR test image
#   telehand_sim --elf telehand.elf [...]          the virtual TeleHand (README.md), in telehand/
# Also configurable on its own (cmake -S firmware/sim -B build/sim), which
# tools/run_avr_tests.sh falls back to when the full native tree cannot configure.
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.20)
  project(tilde_sim C)
  include(${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/build_flags.cmake)
endif()
# What both virtual boards share (the top-level tree adds it for the DeltaHand too).
if(NOT TARGET tilde_sim_common)
  add_subdirectory(common)
endif()
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(SIMAVR IMPORTED_TARGET simavr)
  pkg_check_modules(LIBELF IMPORTED_TARGET libelf)
endif()
if(NOT SIMAVR_FOUND OR NOT LIBELF_FOUND)
  message(WARNING "simavr tools skipped: need pkg-config, libsimavr-dev and libelf-dev "
                  "(apt-get install simavr libsimavr-dev libelf-dev)")
  return()
endif()

# tilde_simavr_tool(<target> <sources>...): C11 on libsimavr, with simavr's log lines.
function(tilde_simavr_tool target)
  add_executable(${target} ${ARGN} common/simavr_log.c)
  set_target_properties(${target} PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  # posix_openpt/grantpt/unlockpt/ptsname are XSI.
  target_compile_definitions(${target} PRIVATE _XOPEN_SOURCE=700)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${target} PRIVATE ${TILDE_WARNINGS})
  # libsimavr.so is linked for the dynamic case; libelf for the static archive.
  target_link_libraries(${target} PRIVATE PkgConfig::SIMAVR PkgConfig::LIBELF)
endfunction()

tilde_simavr_tool(avr_test_runner avr_test_runner.c)

# The virtual TeleHand: the real TeleHand ELF behind ptys/TCP ports, with the
# analog inputs, EEPROM, reset and simulated time driven over a control channel.
tilde_simavr_tool(telehand_sim
  telehand/main.c
  telehand/core.c
  telehand/uart.c
  telehand/adc.c
  telehand/eeprom.c
  telehand/commands.c
  telehand/loop.c
)
target_link_libraries(telehand_sim PRIVATE tilde_sim_common)

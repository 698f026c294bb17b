# Native tools around simavr (built by the top-level native tree).
#   avr_test_runner [--timeout-s S] firmware.elf   runs an AVR test image
#   telehand_sim --elf telehand.elf [...]          the virtual TeleHand (README.md)
# Also configurable on its own (cmake -S firmware/sim -B build/sim), which
# tools/run_avr_tests.sh falls back to when the full native tree cannot configure.
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.20)
  project(tilde_sim C)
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

add_executable(avr_test_runner avr_test_runner.c)
set_target_properties(avr_test_runner PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_definitions(avr_test_runner PRIVATE _POSIX_C_SOURCE=200809L)
target_compile_options(avr_test_runner PRIVATE -Wall -Wextra -Werror)
# libsimavr.so is linked for the dynamic case; libelf for the static archive.
target_link_libraries(avr_test_runner PRIVATE PkgConfig::SIMAVR PkgConfig::LIBELF)

# The virtual TeleHand: the real TeleHand ELF behind ptys/TCP ports, with the
# analog inputs, EEPROM, reset and simulated time driven over a control channel.
add_executable(telehand_sim telehand_sim.c)
set_target_properties(telehand_sim PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
# posix_openpt/grantpt/unlockpt/ptsname are XSI.
target_compile_definitions(telehand_sim PRIVATE _XOPEN_SOURCE=700)
target_compile_options(telehand_sim PRIVATE -Wall -Wextra -Werror)
target_link_libraries(telehand_sim PRIVATE PkgConfig::SIMAVR PkgConfig::LIBELF)

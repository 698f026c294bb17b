# ATmega2560 test images: the portable core + its unit tests under the tiny runner
# (firmware/test/check_runner.cpp), run in simavr by firmware/sim/avr_test_runner.
#   tools/run_avr_tests.sh               build + run, exit status = test result
#   tools/run_avr_tests.sh --split       one image per test file (see below)
#   tools/run_avr_tests.sh --expect-fail proves a failing CHECK fails the run
#
# tilde_tests_avr.elf holds every test. The 8 KB of SRAM is the limit: on AVR all
# const data and string literals (CHECK expressions, case names) live in RAM
# unless placed in flash (PROGMEM). With TILDE_AVR_SPLIT_TESTS=ON each test file
# also gets its own image, tilde_tests_avr_<file>.elf, with only that file's RAM.
include(${CMAKE_SOURCE_DIR}/cmake/avr_firmware.cmake)

option(TILDE_FORCE_FAIL "Add a deliberately failing test case (CI self-check)" OFF)
option(TILDE_AVR_SPLIT_TESTS "Also build one AVR test image per test source" OFF)

# Build what exists, with clean absolute paths (they end up in failure messages
# and in RAM). A missing file is reported, not silently skipped.
set(_core_sources)
set(_test_sources)
set(_missing)
foreach(_list IN ITEMS TILDE_COMMON_SOURCES TILDE_COMMON_TEST_SOURCES)
  foreach(_src IN LISTS ${_list})
    get_filename_component(_src ${_src} ABSOLUTE)
    if(NOT EXISTS ${_src})
      list(APPEND _missing ${_src})
    elseif(_list STREQUAL "TILDE_COMMON_SOURCES")
      list(APPEND _core_sources ${_src})
    else()
      list(APPEND _test_sources ${_src})
    endif()
  endforeach()
endforeach()
if(_missing)
  # Re-run CMake when files appear in (or vanish from) these folders.
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
    ${TILDE_ROOT}/firmware/common/protocol ${TILDE_ROOT}/firmware/test)
  list(JOIN _missing "\n  " _missing_text)
  message(WARNING "AVR test image: these listed sources do not exist yet and are left out:\n  ${_missing_text}")
endif()
get_filename_component(_force_fail ${TILDE_ROOT}/firmware/test/targets/force_fail.cpp ABSOLUTE)
get_filename_component(_include_common ${TILDE_COMMON_INCLUDE} ABSOLUTE)
get_filename_component(_include_test ${TILDE_TEST_INCLUDE} ABSOLUTE)

# The core, the runner and the UART/exit glue, compiled once for all images.
add_library(tilde_avr_test_base OBJECT
  ${_core_sources}
  ${TILDE_ROOT}/firmware/test/check_runner.cpp
  main.cpp)

function(_tilde_avr_test_options target)
  target_include_directories(${target} PRIVATE ${_include_common} ${_include_test})
  tilde_arch_flags(${target} avr)
  # GCC < 6 flags check.hpp's `static const bool tt_case_reg_N = add(...)` as an
  # unused variable (newer GCC does not). Drop this once check.hpp marks it
  # __attribute__((unused)); the native build still has -Wunused-variable.
  if(CMAKE_CXX_COMPILER_VERSION VERSION_LESS 6)
    target_compile_options(${target} PRIVATE -Wno-unused-variable)
  endif()
endfunction()
_tilde_avr_test_options(tilde_avr_test_base)

# tilde_avr_test_image(<name> <test sources>...)
function(tilde_avr_test_image name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:tilde_avr_test_base>)
  if(TILDE_FORCE_FAIL)
    target_sources(${name} PRIVATE ${_force_fail})
  endif()
  _tilde_avr_test_options(${name})
  tilde_avr_image(${name})
endfunction()

tilde_avr_test_image(tilde_tests_avr ${_test_sources})

# Split mode: the per-file images are what `all` builds (and what
# tools/run_avr_tests.sh --split runs); the combined image stays buildable by name.
if(TILDE_AVR_SPLIT_TESTS)
  set_target_properties(tilde_tests_avr PROPERTIES EXCLUDE_FROM_ALL ON)
  foreach(_src IN LISTS _test_sources)
    get_filename_component(_stem ${_src} NAME_WE)
    tilde_avr_test_image(tilde_tests_avr_${_stem} ${_src})
  endforeach()
endif()

# sim_probe.elf: not a unit-test image. A tiny plain avr-libc program that
# sdk/tests/test_telehand_sim.py runs in the virtual TeleHand
# (firmware/sim/telehand_sim) to check its UARTs, ADC, EEPROM and reset.
add_executable(sim_probe sim_probe.cpp)
tilde_arch_flags(sim_probe avr)
tilde_avr_image(sim_probe)

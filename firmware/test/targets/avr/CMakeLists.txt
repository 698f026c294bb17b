# ATmega2560 test image: the portable core + its unit tests under the tiny runner
# (firmware/test/check_runner.cpp), run in simavr by firmware/sim/avr_test_runner.
#   tools/run_avr_tests.sh               build + run, exit status = test result
#   tools/run_avr_tests.sh --expect-fail proves a failing CHECK fails the run
include(${CMAKE_SOURCE_DIR}/cmake/avr_firmware.cmake)

option(TILDE_FORCE_FAIL "Add a deliberately failing test case (CI self-check)" OFF)

# Build what exists: the common sources are still being written. A missing file
# is reported, not silently skipped.
set(_tilde_avr_test_sources)
set(_tilde_missing)
foreach(_src IN LISTS TILDE_COMMON_SOURCES TILDE_COMMON_TEST_SOURCES)
  if(EXISTS ${_src})
    list(APPEND _tilde_avr_test_sources ${_src})
  else()
    list(APPEND _tilde_missing ${_src})
  endif()
endforeach()
if(_tilde_missing)
  # Re-run CMake when files appear in (or vanish from) these folders.
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
    ${TILDE_ROOT}/firmware/common/protocol ${TILDE_ROOT}/firmware/test)
  list(JOIN _tilde_missing "\n  " _tilde_missing_text)
  message(WARNING "AVR test image: these listed sources do not exist yet and are left out:\n  ${_tilde_missing_text}")
endif()

add_executable(tilde_tests_avr
  ${_tilde_avr_test_sources}
  ${TILDE_ROOT}/firmware/test/check_runner.cpp
  main.cpp
)
if(TILDE_FORCE_FAIL)
  target_sources(tilde_tests_avr PRIVATE ${TILDE_ROOT}/firmware/test/targets/force_fail.cpp)
endif()
target_include_directories(tilde_tests_avr PRIVATE ${TILDE_COMMON_INCLUDE} ${TILDE_TEST_INCLUDE})
target_compile_options(tilde_tests_avr PRIVATE ${TILDE_WARNINGS})
# GCC < 6 flags check.hpp's `static const bool tt_case_reg_N = add(...)` as an
# unused variable (newer GCC does not). Drop this once check.hpp marks it
# __attribute__((unused)); the native build still has -Wunused-variable.
if(CMAKE_CXX_COMPILER_VERSION VERSION_LESS 6)
  target_compile_options(tilde_tests_avr PRIVATE -Wno-unused-variable)
endif()
tilde_avr_image(tilde_tests_avr)

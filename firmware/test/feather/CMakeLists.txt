# The Feather board layer under test: the real firmware/deltahand_feather/main.cpp
# (setup(), loop()) on behavioural fakes of the Adafruit SAMD core
# (firmware/test/fake_arduino), the chip models behind the fake Wire. The board's
# hardware files (samd_hw.cpp, samd_flash.cpp) are replaced by fake_samd.cpp; here
# they are only compiled, with our warning flags, against a declarations-only sam.h.
#   tilde_tests_feather   doctest; ctest: one test per case, each in its own process
#                         (main.cpp's globals make a process one board boot)
find_path(DOCTEST_INCLUDE doctest/doctest.h REQUIRED)

set(TILDE_FAKE_ARDUINO ${TILDE_ROOT}/firmware/test/fake_arduino)

add_library(feather_hw_compile_check OBJECT
  ${TILDE_ROOT}/firmware/deltahand_feather/samd_hw.cpp
  ${TILDE_ROOT}/firmware/deltahand_feather/samd_flash.cpp)
target_include_directories(feather_hw_compile_check PRIVATE ${TILDE_FAKE_ARDUINO} ${TILDE_COMMON_INCLUDE})
target_compile_options(feather_hw_compile_check PRIVATE ${TILDE_WARNINGS})

set(TILDE_FEATHER_TESTS
  ${CMAKE_CURRENT_SOURCE_DIR}/test_feather_boot.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/test_feather_usb.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/test_feather_bus.cpp
)
add_executable(tilde_tests_feather
  ${TILDE_ROOT}/firmware/test/native/main.cpp
  ${TILDE_ROOT}/firmware/deltahand_feather/main.cpp
  ${TILDE_FAKE_ARDUINO}/fake_core.cpp
  ${TILDE_FAKE_ARDUINO}/fake_wire.cpp
  fake_samd.cpp
  rig.cpp
  ${TILDE_FEATHER_TESTS}
)
target_compile_definitions(tilde_tests_feather PRIVATE TILDE_TEST_DOCTEST)
target_include_directories(tilde_tests_feather PRIVATE ${TILDE_FAKE_ARDUINO} ${TILDE_TEST_INCLUDE}
  ${TILDE_ROOT}/firmware ${DOCTEST_INCLUDE})
target_compile_options(tilde_tests_feather PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_tests_feather PRIVATE tilde_sim_models)

# One ctest per TEST_CASE, found in the sources; it passes only if exactly that one
# case ran and passed (a name that matches nothing fails too).
foreach(src ${TILDE_FEATHER_TESTS})
  file(STRINGS ${src} cases REGEX "^TEST_CASE\\(\"")
  foreach(line ${cases})
    string(REGEX REPLACE "^TEST_CASE\\(\"([^\"]*)\"\\).*" "\\1" name "${line}")
    add_test(NAME "${name}" COMMAND tilde_tests_feather "--test-case=${name}")
    set_tests_properties("${name}" PROPERTIES
      PASS_REGULAR_EXPRESSION "test cases: +1 \\| +1 passed \\| +0 failed")
  endforeach()
endforeach()

# Native unit tests (doctest), the ctypes helper for cross-language tests, and the
# libFuzzer harness when building with clang.
find_path(DOCTEST_INCLUDE doctest/doctest.h REQUIRED)

add_library(tilde_common STATIC ${TILDE_COMMON_SOURCES})
target_include_directories(tilde_common PUBLIC ${TILDE_COMMON_INCLUDE})
target_compile_options(tilde_common PRIVATE ${TILDE_WARNINGS})
set_target_properties(tilde_common PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_executable(tilde_tests main.cpp ${TILDE_COMMON_TEST_SOURCES})
target_compile_definitions(tilde_tests PRIVATE TILDE_TEST_DOCTEST)
target_include_directories(tilde_tests PRIVATE ${TILDE_TEST_INCLUDE} ${DOCTEST_INCLUDE})
target_compile_options(tilde_tests PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_tests PRIVATE tilde_common)
add_test(NAME common_unit_tests COMMAND tilde_tests)

# Shared library loaded by the Python tests with ctypes.
add_library(tilde_proto_host SHARED proto_host.cpp)
target_include_directories(tilde_proto_host PRIVATE ${TILDE_COMMON_INCLUDE})
target_compile_options(tilde_proto_host PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_proto_host PRIVATE tilde_common)

add_executable(tilde_bench_native bench_native.cpp)
target_compile_options(tilde_bench_native PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_bench_native PRIVATE tilde_common)

# The file set `pio test -e native` builds: every file at the root of test_dir plus
# all of common/, with PlatformIO's doctest main. Catches a layout PlatformIO would reject.
file(GLOB TILDE_PIO_TEST_SOURCES ${TILDE_ROOT}/firmware/test/*.cpp)
file(GLOB_RECURSE TILDE_PIO_COMMON_SOURCES ${TILDE_ROOT}/firmware/common/*.cpp)
add_executable(tilde_tests_pio_layout ${TILDE_PIO_TEST_SOURCES} ${TILDE_PIO_COMMON_SOURCES})
target_compile_definitions(tilde_tests_pio_layout PRIVATE TILDE_TEST_DOCTEST TILDE_PIO_DOCTEST_MAIN)
target_include_directories(tilde_tests_pio_layout PRIVATE ${TILDE_TEST_INCLUDE} ${TILDE_COMMON_INCLUDE} ${DOCTEST_INCLUDE})
target_compile_options(tilde_tests_pio_layout PRIVATE ${TILDE_WARNINGS})
# PlatformIO's runner ignores the exit code (no-exitcode); here a failure must fail.
add_test(NAME pio_layout_tests COMMAND tilde_tests_pio_layout --no-exitcode=false)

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

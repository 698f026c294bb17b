# Register-level models of the DeltaHand's I2C chips (host only), the native SIL tests
# of the real drivers against them, and the bus-budget benchmark.
#   tilde_sim_models   SimI2cBus, Ads1015Model, Pca9685Model (TILDE_SIM_MODEL_SOURCES)
#   tilde_tests_sil    doctest, TILDE_SIL_TEST_SOURCES; ctest: sil_unit_tests
#   tilde_bench_bus    bus time per control cycle at 400 kHz (prints BENCH lines)
# tilde_common is defined in firmware/test/native (target names resolve at generate time).
find_path(DOCTEST_INCLUDE doctest/doctest.h REQUIRED)

add_library(tilde_sim_models STATIC ${TILDE_SIM_MODEL_SOURCES})
target_include_directories(tilde_sim_models PUBLIC ${TILDE_COMMON_INCLUDE} ${TILDE_SIM_INCLUDE})
target_compile_options(tilde_sim_models PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_sim_models PUBLIC tilde_common)

add_executable(tilde_tests_sil ${TILDE_ROOT}/firmware/test/native/main.cpp ${TILDE_SIL_TEST_SOURCES})
target_compile_definitions(tilde_tests_sil PRIVATE TILDE_TEST_DOCTEST)
target_include_directories(tilde_tests_sil PRIVATE ${TILDE_TEST_INCLUDE} ${TILDE_ROOT}/firmware ${DOCTEST_INCLUDE})
target_compile_options(tilde_tests_sil PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_tests_sil PRIVATE tilde_sim_models)
add_test(NAME sil_unit_tests COMMAND tilde_tests_sil)

add_executable(tilde_bench_bus ${TILDE_ROOT}/firmware/test/sil/bench_bus.cpp)
target_include_directories(tilde_bench_bus PRIVATE ${TILDE_ROOT}/firmware)
target_compile_options(tilde_bench_bus PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_bench_bus PRIVATE tilde_sim_models)

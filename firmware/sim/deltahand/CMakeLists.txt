# The virtual DeltaHand (firmware/sim/README.md): the real DeltaHand firmware core on
# the chip models and actuator plants, behind ptys / TCP ports (firmware/sim/common, as the
# virtual TeleHand). Host only, no simavr.
#   deltahand_sim [--host pty|tcp:PORT] [--twin pty|tcp:PORT|dev:PATH] [--control ...] ...
#   tilde_tests_deltahand_sim   doctest of its pieces (firmware/test/sil/test_deltahand_sim.cpp) and
#                               of a motor wing's power cut (test_wing_power.cpp), and of
#                               firmware/sim/common (test_sim_common.cpp);
#                               ctest: deltahand_sim_unit_tests
add_library(deltahand_sim_core STATIC
  harness.cpp
  commands.cpp
  board.cpp
  motor_checker.cpp
  ports.cpp
  control.cpp
  file_storage.cpp
  trace.cpp
)
# posix_openpt/grantpt/unlockpt/ptsname are XSI.
target_compile_definitions(deltahand_sim_core PUBLIC _XOPEN_SOURCE=700 _DEFAULT_SOURCE)
target_include_directories(deltahand_sim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${TILDE_ROOT}/firmware)
target_compile_options(deltahand_sim_core PRIVATE ${TILDE_WARNINGS})
target_link_libraries(deltahand_sim_core PUBLIC tilde_sim_models tilde_sim_common)

add_executable(deltahand_sim main.cpp)
target_compile_options(deltahand_sim PRIVATE ${TILDE_WARNINGS})
target_link_libraries(deltahand_sim PRIVATE deltahand_sim_core)

find_path(DOCTEST_INCLUDE doctest/doctest.h REQUIRED)
add_executable(tilde_tests_deltahand_sim ${TILDE_ROOT}/firmware/test/native/main.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_deltahand_sim.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_wing_power.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_sim_common.cpp)
target_compile_definitions(tilde_tests_deltahand_sim PRIVATE TILDE_TEST_DOCTEST)
target_include_directories(tilde_tests_deltahand_sim PRIVATE ${DOCTEST_INCLUDE})
target_compile_options(tilde_tests_deltahand_sim PRIVATE ${TILDE_WARNINGS})
target_link_libraries(tilde_tests_deltahand_sim PRIVATE deltahand_sim_core)
add_test(NAME deltahand_sim_unit_tests COMMAND tilde_tests_deltahand_sim)

# What both virtual boards share, in C11 with C++-callable headers (firmware/sim/README.md):
#   tilde_sim_common   messages and setup failures, strict parsing, signals and the IO wait
#                      (sim_util), byte rings, serial ports on ptys / TCP / devices
#                      (sim_port), the control channel (sim_ctrl), the event trace
#                      (sim_trace), realtime pacing (sim_pace)
# simavr_log.c (simavr's log lines) is compiled into the two libsimavr programs instead.
add_library(tilde_sim_common STATIC
  sim_util.c
  sim_ring.c
  sim_port.c
  sim_ctrl.c
  sim_trace.c
  sim_pace.c
)
set_target_properties(tilde_sim_common PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
# posix_openpt/grantpt/unlockpt/ptsname are XSI.
target_compile_definitions(tilde_sim_common PRIVATE _XOPEN_SOURCE=700)
target_include_directories(tilde_sim_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_compile_options(tilde_sim_common PRIVATE ${TILDE_WARNINGS})

/* simavr's log lines on stderr, prefixed "simavr: ", up to the core's log level
 * (errors only before a core exists). For the programs on libsimavr: avr_test_runner
 * and telehand_sim. */
#ifndef TILDE_SIMAVR_LOG_H
#define TILDE_SIMAVR_LOG_H

#include <sim_avr.h>

/* Installs the logger with avr_global_logger_set(). */
void simavr_log_install(void);

#endif

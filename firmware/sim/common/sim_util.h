/* What every host simulator needs: messages and setup failures on stderr under the
 * program's name, the host's monotonic clock, strict number parsing, SIGINT/SIGTERM
 * delivered only while waiting for IO, and that wait. C, callable from C++. */
#ifndef TILDE_SIM_UTIL_H
#define TILDE_SIM_UTIL_H

#include <signal.h>
#include <stdint.h>
#include <sys/select.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_EXIT_SETUP 1 /* bad arguments or setup failure */

/* The prefix of every message ("telehand_sim"); set once in main(). */
void sim_set_program(const char* name);
const char* sim_program(void);

/* "<program>: <text>\n" on stderr. */
void sim_info(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
/* sim_info, then exit(SIM_EXIT_SETUP). */
void sim_die(const char* fmt, ...) __attribute__((format(printf, 1, 2), noreturn));

/* Host CLOCK_MONOTONIC in seconds. */
double sim_wall_now(void);

/* A whole number in 0..max (decimal, 0x hex or 0 octal; no sign): 0, else -1. */
int sim_parse_u64(const char* s, uint64_t max, uint64_t* out);

int sim_set_nonblock(int fd);

/* SIGINT/SIGTERM blocked except inside sim_wait(), where they set sim_signal;
 * SIGPIPE ignored (a peer that left is seen on its socket). */
void sim_install_signals(void);
extern volatile sig_atomic_t sim_signal;

/* Adds fd to set (if it fits) and raises *maxfd. */
void sim_fd_add(int fd, fd_set* set, int* maxfd);
/* pselect() with signals unblocked; timeout_s < 0: no limit. Its result. */
int sim_wait(int maxfd, fd_set* rd, fd_set* wr, double timeout_s);
/* Lowers *timeout_s (negative: none yet) to `left` seconds, at least 0. */
void sim_timeout_min(double* timeout_s, double left);

#ifdef __cplusplus
}
#endif

#endif

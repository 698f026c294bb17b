#include "common/sim_util.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static const char* g_program = "sim";
volatile sig_atomic_t sim_signal;

void sim_set_program(const char* name) { g_program = name; }

const char* sim_program(void) { return g_program; }

static void vinfo(const char* fmt, va_list ap) {
  fprintf(stderr, "%s: ", g_program);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
}

void sim_info(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vinfo(fmt, ap);
  va_end(ap);
}

void sim_die(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vinfo(fmt, ap);
  va_end(ap);
  exit(SIM_EXIT_SETUP);
}

double sim_wall_now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

int sim_parse_u64(const char* s, uint64_t max, uint64_t* out) {
  if (s == NULL || *s == '\0' || s[0] == '-' || s[0] == '+') {
    return -1;
  }
  char* end = NULL;
  errno = 0;
  const unsigned long long v = strtoull(s, &end, 0);
  if (errno != 0 || end == s || *end != '\0' || v > max) {
    return -1;
  }
  *out = (uint64_t)v;
  return 0;
}

int sim_set_nonblock(int fd) {
  const int fl = fcntl(fd, F_GETFL);
  return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

static void on_signal(int sig) { sim_signal = sig; }

void sim_install_signals(void) {
  sigset_t block;
  sigemptyset(&block);
  sigaddset(&block, SIGINT);
  sigaddset(&block, SIGTERM);
  sigprocmask(SIG_BLOCK, &block, NULL); /* delivered only inside pselect() */
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);
}

void sim_fd_add(int fd, fd_set* set, int* maxfd) {
  if (fd >= 0 && fd < FD_SETSIZE) {
    FD_SET(fd, set);
    if (fd > *maxfd) {
      *maxfd = fd;
    }
  }
}

int sim_wait(int maxfd, fd_set* rd, fd_set* wr, double timeout_s) {
  struct timespec ts;
  struct timespec* tsp = NULL;
  if (timeout_s >= 0.0) {
    ts.tv_sec = (time_t)timeout_s;
    ts.tv_nsec = (long)((timeout_s - (double)ts.tv_sec) * 1e9);
    tsp = &ts;
  }
  sigset_t unblocked;
  sigemptyset(&unblocked);
  return pselect(maxfd + 1, rd, wr, NULL, tsp, &unblocked);
}

void sim_timeout_min(double* timeout_s, double left) {
  if (*timeout_s < 0.0 || left < *timeout_s) {
    *timeout_s = left > 0.0 ? left : 0.0;
  }
}

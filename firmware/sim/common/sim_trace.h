/* A simulator's event trace: "<stamp> <event> ..." lines appended to a file, buffered
 * in memory (1 MiB) and written out on sim_trace_flush(). The stamp is the caller's
 * clock (cycles, microseconds). Without a file every call is a no-op. C, callable
 * from C++. */
#ifndef TILDE_SIM_TRACE_H
#define TILDE_SIM_TRACE_H

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  FILE* file;
  char* buf;
  size_t len;
} sim_trace_t;

/* Opens `path` for appending: 0, else -1 (errno set). */
int sim_trace_open(sim_trace_t* t, const char* path);
void sim_trace_flush(sim_trace_t* t);
/* Flushes and closes. */
void sim_trace_close(sim_trace_t* t);

void sim_trace_byte_on(sim_trace_t* t, uint64_t stamp, const char* event, uint8_t b);
/* "<stamp> <event> <hh>": inline, as it runs for every byte on a link. */
static inline void sim_trace_byte(sim_trace_t* t, uint64_t stamp, const char* event, uint8_t b) {
  if (t->file != NULL) {
    sim_trace_byte_on(t, stamp, event, b);
  }
}
/* "<stamp> <printf text>" */
void sim_trace_line(sim_trace_t* t, uint64_t stamp, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
void sim_trace_vline(sim_trace_t* t, uint64_t stamp, const char* fmt, va_list ap);
/* "<stamp> wall <ns0> <ns1>": a run slice's host time, without printf (one per slice). */
void sim_trace_wall(sim_trace_t* t, uint64_t stamp, uint64_t ns0, uint64_t ns1);

#ifdef __cplusplus
}
#endif

#endif

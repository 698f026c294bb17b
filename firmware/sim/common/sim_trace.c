#include "common/sim_trace.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "common/sim_util.h"

#define TRACE_BUF_BYTES ((size_t)1 << 20)
#define LINE_MAX_TEXT 560 /* printf text of one line, at most */

int sim_trace_open(sim_trace_t* t, const char* path) {
  sim_trace_close(t);
  t->file = fopen(path, "a");
  if (t->file == NULL) {
    return -1;
  }
  t->buf = malloc(TRACE_BUF_BYTES);
  if (t->buf == NULL) {
    sim_die("out of memory");
  }
  t->len = 0;
  return 0;
}

void sim_trace_flush(sim_trace_t* t) {
  if (t->file != NULL && t->len > 0) {
    if (fwrite(t->buf, 1, t->len, t->file) != t->len) {
      sim_info("trace write failed: %s", strerror(errno));
    }
    fflush(t->file);
  }
  t->len = 0;
}

void sim_trace_close(sim_trace_t* t) {
  sim_trace_flush(t);
  if (t->file != NULL) {
    fclose(t->file);
    t->file = NULL;
  }
  free(t->buf);
  t->buf = NULL;
}

static char* put_u64(char* p, uint64_t v) {
  char tmp[24];
  int n = 0;
  do {
    tmp[n++] = (char)('0' + v % 10u);
    v /= 10u;
  } while (v != 0);
  while (n > 0) {
    *p++ = tmp[--n];
  }
  return p;
}

/* Room for n bytes at the end of the buffer; returns where they go. */
static char* reserve(sim_trace_t* t, size_t n) {
  if (t->len + n > TRACE_BUF_BYTES) {
    sim_trace_flush(t);
  }
  return t->buf + t->len;
}

void sim_trace_byte_on(sim_trace_t* t, uint64_t stamp, const char* event, uint8_t b) {
  static const char hex[] = "0123456789abcdef";
  char* const start = reserve(t, 64);
  char* p = put_u64(start, stamp);
  *p++ = ' ';
  for (int i = 0; event[i] != '\0' && i < 16; ++i) {
    *p++ = event[i];
  }
  *p++ = ' ';
  *p++ = hex[b >> 4];
  *p++ = hex[b & 15u];
  *p++ = '\n';
  t->len += (size_t)(p - start);
}

void sim_trace_vline(sim_trace_t* t, uint64_t stamp, const char* fmt, va_list ap) {
  if (t->file == NULL) {
    return;
  }
  char* const start = reserve(t, LINE_MAX_TEXT + 40);
  char* p = put_u64(start, stamp);
  *p++ = ' ';
  const int n = vsnprintf(p, LINE_MAX_TEXT, fmt, ap);
  if (n < 0) {
    return;
  }
  p += n < LINE_MAX_TEXT - 1 ? n : LINE_MAX_TEXT - 1;
  *p++ = '\n';
  t->len += (size_t)(p - start);
}

void sim_trace_line(sim_trace_t* t, uint64_t stamp, const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  sim_trace_vline(t, stamp, fmt, ap);
  va_end(ap);
}

void sim_trace_wall(sim_trace_t* t, uint64_t stamp, uint64_t ns0, uint64_t ns1) {
  if (t->file == NULL) {
    return;
  }
  char* const start = reserve(t, 80);
  char* p = put_u64(start, stamp);
  memcpy(p, " wall ", 6);
  p = put_u64(p + 6, ns0);
  *p++ = ' ';
  p = put_u64(p, ns1);
  *p++ = '\n';
  t->len += (size_t)(p - start);
}

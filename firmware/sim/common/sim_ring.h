/* A byte ring of fixed capacity (malloc'd once). The per-byte calls are inline: the
 * virtual TeleHand pushes and pops every UART byte through one. */
#ifndef TILDE_SIM_RING_H
#define TILDE_SIM_RING_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  uint8_t* buf;
  size_t cap;
  size_t head; /* index of the oldest byte */
  size_t len;
} sim_ring_t;

/* Dies (setup failure) when out of memory. */
void sim_ring_init(sim_ring_t* r, size_t cap);
void sim_ring_free(sim_ring_t* r);

static inline int sim_ring_push(sim_ring_t* r, uint8_t b) {
  if (r->len == r->cap) {
    return 0;
  }
  r->buf[(r->head + r->len) % r->cap] = b;
  r->len++;
  return 1;
}

static inline uint8_t sim_ring_pop(sim_ring_t* r) {
  const uint8_t b = r->buf[r->head];
  r->head = (r->head + 1U) % r->cap;
  r->len--;
  return b;
}

/* Longest run of stored bytes starting at the head. */
static inline size_t sim_ring_contig(const sim_ring_t* r) {
  const size_t to_end = r->cap - r->head;
  return r->len < to_end ? r->len : to_end;
}

/* Longest run of free space after the tail; *at points to it. */
static inline size_t sim_ring_free_contig(const sim_ring_t* r, uint8_t** at) {
  const size_t tail = (r->head + r->len) % r->cap;
  const size_t space = r->cap - r->len;
  const size_t to_end = r->cap - tail;
  *at = r->buf + tail;
  return space < to_end ? space : to_end;
}

static inline void sim_ring_consume(sim_ring_t* r, size_t n) {
  r->head = (r->head + n) % r->cap;
  r->len -= n;
}

/* Appends what fits of data[0..n); returns how much that was. */
size_t sim_ring_write(sim_ring_t* r, const uint8_t* data, size_t n);
/* Moves up to n bytes from the head to dst; returns how many. */
size_t sim_ring_read(sim_ring_t* r, uint8_t* dst, size_t n);

#ifdef __cplusplus
}
#endif

#endif

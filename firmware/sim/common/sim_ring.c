#include "common/sim_ring.h"

#include <stdlib.h>
#include <string.h>

#include "common/sim_util.h"

void sim_ring_init(sim_ring_t* r, size_t cap) {
  r->buf = malloc(cap);
  if (r->buf == NULL) {
    sim_die("out of memory");
  }
  r->cap = cap;
  r->head = 0;
  r->len = 0;
}

void sim_ring_free(sim_ring_t* r) {
  free(r->buf);
  r->buf = NULL;
  r->cap = 0;
  r->head = 0;
  r->len = 0;
}

size_t sim_ring_write(sim_ring_t* r, const uint8_t* data, size_t n) {
  size_t done = 0;
  while (done < n && r->len < r->cap) {
    uint8_t* at = NULL;
    size_t k = sim_ring_free_contig(r, &at);
    if (k > n - done) {
      k = n - done;
    }
    memcpy(at, data + done, k);
    r->len += k;
    done += k;
  }
  return done;
}

size_t sim_ring_read(sim_ring_t* r, uint8_t* dst, size_t n) {
  size_t done = 0;
  while (done < n && r->len > 0) {
    size_t k = sim_ring_contig(r);
    if (k > n - done) {
      k = n - done;
    }
    memcpy(dst + done, r->buf + r->head, k);
    sim_ring_consume(r, k);
    done += k;
  }
  return done;
}

/* Realtime pacing, the same for both virtual boards: simulated time follows the wall
 * clock in slices; a slice runs only once `slice_min` of simulated time is due (slices
 * cut to the few ticks that came due while the last one ran are all overhead, and kept
 * the process spinning on a whole core), at most `slice_max`; further behind than
 * `max_lag` (the host too slow, or the machine stalled), that time is given up rather
 * than caught up in a burst, and counted. Ticks are the caller's clock (cycles, ns).
 * C, callable from C++. */
#ifndef TILDE_SIM_PACE_H
#define TILDE_SIM_PACE_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  double ticks_per_s;
  uint64_t slice_min, slice_max, max_lag;
  int verbose;
  double wall0; /* the wall clock at ticks t0 */
  uint64_t t0;
  uint64_t lag_events;
  double lag_s;
} sim_pace_t;

/* Anchors simulated `now` to the wall clock now. */
void sim_pace_start(sim_pace_t* p, uint64_t now);
/* Where the next slice from `now` stops; `now` when none is due yet, with *wait_s
 * set to how long until one is. */
uint64_t sim_pace_next(sim_pace_t* p, uint64_t now, double* wait_s);

#ifdef __cplusplus
}
#endif

#endif

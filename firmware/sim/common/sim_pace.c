#include "common/sim_pace.h"

#include "common/sim_util.h"

void sim_pace_start(sim_pace_t* p, uint64_t now) {
  p->wall0 = sim_wall_now();
  p->t0 = now;
}

uint64_t sim_pace_next(sim_pace_t* p, uint64_t now, double* wait_s) {
  const double wall = sim_wall_now();
  uint64_t target = p->t0 + (uint64_t)((wall - p->wall0) * p->ticks_per_s);
  if (target > now + p->max_lag) { /* cannot keep up: give the lost time up */
    p->lag_events++;
    p->lag_s += (double)(target - now) / p->ticks_per_s;
    if (p->verbose) {
      sim_info("realtime: %.1f ms behind the wall clock at %.6f simulated s; that time is given up",
               (double)(target - now) * 1e3 / p->ticks_per_s, (double)now / p->ticks_per_s);
    }
    p->wall0 = wall;
    p->t0 = now;
    target = now;
  }
  if (target >= now + p->slice_min) {
    return target < now + p->slice_max ? target : now + p->slice_max;
  }
  *wait_s = (double)(now + p->slice_min - target) / p->ticks_per_s;
  return now;
}

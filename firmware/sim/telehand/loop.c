/* The virtual TeleHand's event loop: IO between slices, simulated time paced per mode
 * (realtime, fast, lockstep), the deferred `run` replies. */
#include <inttypes.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

/* Waits up to timeout_s (negative: no limit) for IO, then serves it. */
static void io_poll(double timeout_s) {
  fd_set rd, wr;
  FD_ZERO(&rd);
  FD_ZERO(&wr);
  int maxfd = -1;
  for (int i = 0; i < 2; ++i) {
    sim_port_add_fds(&g.uart[i].port, &rd, &wr, &maxfd, &timeout_s);
  }
  sim_ctrl_add_fds(&g.ctrl, &rd, &maxfd);
  if (g.trace.file != NULL && g.trace.len > 0) {
    sim_timeout_min(&timeout_s, g.trace_next_flush - sim_wall_now());
  }
  const int n = sim_wait(maxfd, &rd, &wr, timeout_s);
  if (g.trace.file != NULL && sim_wall_now() >= g.trace_next_flush) {
    sim_trace_flush(&g.trace);
    g.trace_next_flush = sim_wall_now() + TRACE_FLUSH_S;
  }
  if (n <= 0) {
    return;
  }
  /* UART input first: bytes a client wrote before its "run" go in before it. */
  for (int i = 0; i < 2; ++i) {
    sim_port_service(&g.uart[i].port, &rd, &wr);
  }
  sim_ctrl_service(&g.ctrl, &rd);
}

static void finish_run_if_due(void) {
  if (g.run_pending && now_cycles() >= g.run_target) {
    g.run_pending = 0;
    sim_trace_flush(&g.trace);
    sim_ctrl_reply(&g.ctrl, g.ctrl.waiting, "ok %" PRIu64, cycles_to_us(now_cycles()));
    sim_ctrl_resume(&g.ctrl);
  }
}

int main_loop(void) {
  const uint64_t slice_max = us_to_cycles(SLICE_MAX_US);
  g.pace.ticks_per_s = (double)g.freq;
  g.pace.slice_min = us_to_cycles(SLICE_RT_US);
  g.pace.slice_max = slice_max;
  g.pace.max_lag = us_to_cycles(RT_MAX_LAG_US);
  g.pace.verbose = g.verbose;
  sim_pace_start(&g.pace, now_cycles());
  for (;;) {
    if (sim_signal || g.quit) {
      return 0;
    }
    const uint64_t now = now_cycles();
    if (g.limit_cycles != 0 && now >= g.limit_cycles) {
      return 0;
    }
    apply_due_events();
    finish_run_if_due();
    if (g.ctrl.eof && !g.run_pending) {
      return 0; /* stdin closed and all it asked for is done */
    }

    uint64_t stop = now;
    double wait_s = 0.0;
    if (g.mode == MODE_FAST) {
      stop = now + slice_max;
    } else if (g.mode == MODE_LOCKSTEP) {
      if (g.run_pending) {
        stop = now + slice_max;
      } else {
        wait_s = -1.0;
      }
    } else {
      stop = sim_pace_next(&g.pace, now, &wait_s);
    }
    if (stop > now) {
      if (g.run_pending && g.run_target < stop) {
        stop = g.run_target;
      }
      if (g.n_events > 0 && g.events[0].cycle < stop) {
        stop = g.events[0].cycle;
      }
      if (g.limit_cycles != 0 && g.limit_cycles < stop) {
        stop = g.limit_cycles;
      }
    }

    io_poll(stop > now ? 0.0 : wait_s);
    if (sim_signal || g.quit) {
      return 0;
    }
    if (stop <= now || (g.mode == MODE_LOCKSTEP && !g.run_pending)) {
      continue; /* io_poll may have started a run; recompute */
    }
    for (int i = 0; i < 2; ++i) {
      sim_port_probe(&g.uart[i].port, 1); /* no output lost to a port opened just now */
      uart_feed(&g.uart[i]);
    }
    const double t0 = g.trace_wall ? sim_wall_now() : 0.0;
    const int state = run_until(stop);
    if (g.trace_wall) { /* what ran from `now` executed between t0 and t1 on the host's clock */
      const double t1 = sim_wall_now();
      sim_trace_wall(&g.trace, now, (uint64_t)(t0 * 1e9 + 0.5), (uint64_t)(t1 * 1e9 + 0.5));
    }
    for (int i = 0; i < 2; ++i) {
      sim_port_flush(&g.uart[i].port);
    }
    if (state == cpu_Crashed) {
      sim_info("CRASH: the core crashed at PC 0x%05x after %.6f simulated s", (unsigned)g.avr->pc,
               (double)now_cycles() / (double)g.freq);
      return EXIT_CRASH;
    }
    if (state == cpu_Done) {
      sim_info("the firmware stopped for good at PC 0x%05x after %.6f simulated s (sleep with interrupts off, or "
               "exit())",
               (unsigned)g.avr->pc, (double)now_cycles() / (double)g.freq);
      return EXIT_HALTED;
    }
  }
}

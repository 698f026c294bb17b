/*
 * telehand_sim: the virtual TeleHand. Runs the real TeleHand ELF (ATmega2560,
 * 16 MHz) in libsimavr and exposes the board to host programs:
 *
 *   telehand_sim --elf PATH [--uart0 pty|tcp:PORT] [--uart1 pty|tcp:PORT]
 *                [--control tcp:PORT|stdin] [--mode realtime|fast|lockstep]
 *                [--eeprom FILE] [--trace FILE] [--trace-wall] [--seconds S] [--simavr-uart-timing]
 *                [--verbose]
 *
 *   UART0 (host link) and UART1 (twin link) are each a pty or a TCP socket on
 *   127.0.0.1 (port 0: pick a free one). The 16 analog inputs A0..A15 are set in
 *   millivolts from the control channel, a line-based text protocol (see
 *   firmware/sim/README.md for the full reference). At startup, once every port
 *   exists, stdout gets one line per port, then READY:
 *       UART0 /dev/pts/7
 *       UART1 tcp:127.0.0.1:40123
 *       CONTROL tcp:127.0.0.1:40124
 *       READY
 *
 * Time: every observable event is stamped with the simulated cycle count
 * (monotonic across resets). --mode realtime paces simulated time to the wall
 * clock, fast runs flat out, lockstep advances only on "run <us>".
 *
 * Work-arounds for Debian's simavr 1.6 (see README.md): the ADC data registers
 * are served here (adc.c); the UART receiver is modelled here and the UART frame
 * time recomputed from the real frame format (uart.c).
 *
 * Exit status: 0 normal end (quit, SIGINT/SIGTERM, --seconds reached), 1 bad
 * arguments or setup failure (ELF load, ports), 2 the core crashed, 3 the
 * firmware stopped for good (sleep with interrupts off).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

static void usage(FILE* f, const char* argv0) {
  fprintf(f,
          "usage: %s --elf PATH [--uart0 pty|tcp:PORT] [--uart1 pty|tcp:PORT]\n"
          "       [--control tcp:PORT|stdin] [--mode realtime|fast|lockstep] [--eeprom FILE]\n"
          "       [--trace FILE] [--trace-wall] [--seconds S] [--simavr-uart-timing] [--verbose]\n"
          "TCP ports bind 127.0.0.1; port 0 picks a free one. See firmware/sim/README.md.\n",
          argv0);
}

static void parse_port(const char* opt, const char* s, sim_port_spec_t* spec, int control) {
  if (sim_parse_port_spec(s, !control, 0, control, spec) != 0) {
    sim_die("bad %s value '%s' (expected %s)", opt, s, control ? "tcp:PORT or stdin" : "pty or tcp:PORT");
  }
}

/* Options into g; returns the trace path (NULL: none) and the port specs. */
static const char* parse_args(int argc, char** argv, sim_port_spec_t uart[2], sim_port_spec_t* control) {
  g.mode = MODE_REALTIME;
  parse_port("--uart0", "pty", &uart[0], 0);
  parse_port("--uart1", "pty", &uart[1], 0);
  parse_port("--control", "tcp:0", control, 1);
  const char* trace_path = NULL;
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    const int has_value = i + 1 < argc;
    if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) {
      usage(stdout, argv[0]);
      exit(0);
    } else if (strcmp(a, "--verbose") == 0 || strcmp(a, "-v") == 0) {
      g.verbose = 1;
    } else if (strcmp(a, "--trace-wall") == 0) {
      g.trace_wall = 1;
    } else if (strcmp(a, "--simavr-uart-timing") == 0) {
      g.simavr_uart_timing = 1;
    } else if (!has_value) {
      usage(stderr, argv[0]);
      sim_die("option '%s' is unknown or needs a value", a);
    } else if (strcmp(a, "--elf") == 0) {
      g.elf_path = argv[++i];
    } else if (strcmp(a, "--uart0") == 0) {
      parse_port(a, argv[++i], &uart[0], 0);
    } else if (strcmp(a, "--uart1") == 0) {
      parse_port(a, argv[++i], &uart[1], 0);
    } else if (strcmp(a, "--control") == 0) {
      parse_port(a, argv[++i], control, 1);
    } else if (strcmp(a, "--mode") == 0) {
      const char* m = argv[++i];
      if (strcmp(m, "realtime") == 0) {
        g.mode = MODE_REALTIME;
      } else if (strcmp(m, "fast") == 0) {
        g.mode = MODE_FAST;
      } else if (strcmp(m, "lockstep") == 0) {
        g.mode = MODE_LOCKSTEP;
      } else {
        sim_die("bad --mode '%s' (realtime, fast or lockstep)", m);
      }
    } else if (strcmp(a, "--eeprom") == 0) {
      g.eeprom_path = argv[++i];
    } else if (strcmp(a, "--trace") == 0) {
      trace_path = argv[++i];
    } else if (strcmp(a, "--seconds") == 0) {
      char* end = NULL;
      errno = 0;
      const double s = strtod(argv[++i], &end);
      if (errno != 0 || end == argv[i] || *end != '\0' || !(s > 0.0) || s > 1e9) {
        sim_die("bad --seconds value '%s'", argv[i]);
      }
      g.limit_cycles = (uint64_t)(s * (double)SIM_FREQ);
    } else {
      usage(stderr, argv[0]);
      sim_die("unknown option '%s'", a);
    }
  }
  if (g.elf_path == NULL) {
    usage(stderr, argv[0]);
    sim_die("--elf is required");
  }
  return trace_path;
}

int main(int argc, char** argv) {
  sim_set_program("telehand_sim");
  /* simavr prints some notes with printf: keep the real stdout for our lines. */
  const int out_fd = dup(STDOUT_FILENO);
  if (out_fd < 0 || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
    perror("telehand_sim: dup");
    return SIM_EXIT_SETUP;
  }
  g.out = fdopen(out_fd, "w");
  if (g.out == NULL) {
    perror("telehand_sim: fdopen");
    return SIM_EXIT_SETUP;
  }
  sim_port_spec_t uart_spec[2];
  sim_port_spec_t control_spec;
  const char* trace_path = parse_args(argc, argv, uart_spec, &control_spec);
  if (trace_path != NULL && sim_trace_open(&g.trace, trace_path) != 0) {
    sim_die("cannot open trace file '%s': %s", trace_path, strerror(errno));
  }
  for (int i = 0; i < 2; ++i) {
    uart_port_t* u = &g.uart[i];
    u->index = i;
    snprintf(u->label, sizeof u->label, "UART%d", i);
    sim_port_init(&u->port, u->label, &uart_spec[i], g.verbose);
  }
  sim_ctrl_init(&g.ctrl, &control_spec, out_fd, handle_command, NULL);
  sim_install_signals();

  setup_core();
  for (int i = 0; i < 2; ++i) {
    uart_attach(&g.uart[i]);
  }
  adc_attach();
  eeprom_load();

  for (int i = 0; i < 2; ++i) {
    uart_open(&g.uart[i]);
  }
  char err[512];
  if (sim_ctrl_open(&g.ctrl, err, sizeof err) != 0) {
    sim_die("%s", err);
  }
  sim_trace_line(&g.trace, now_cycles(), "start freq=%u elf=%s", (unsigned)g.freq, g.elf_path);
  uart_print(&g.uart[0]);
  uart_print(&g.uart[1]);
  char name[64];
  sim_ctrl_name(&g.ctrl, name, sizeof name);
  fprintf(g.out, "CONTROL %s\n", name);
  fprintf(g.out, "READY\n");
  fflush(g.out);

  g.wall_start = sim_wall_now();
  g.trace_next_flush = g.wall_start + TRACE_FLUSH_S;
  const int rc = main_loop();

  sim_trace_line(&g.trace, now_cycles(), "end");
  sim_trace_close(&g.trace);
  if (g.eeprom_path != NULL && eeprom_save() != 0) {
    sim_info("EEPROM not saved");
  }
  const double wall = sim_wall_now() - g.wall_start;
  sim_info("%s: %.3f simulated s in %.3f s wall (%.2fx real time; %.2fx while running)%s", g.elf_path,
           (double)now_cycles() / (double)g.freq, wall, speed_x(), max_speed_x(),
           sim_signal ? ", stopped by a signal" : "");
  avr_terminate(g.avr);
  return rc;
}

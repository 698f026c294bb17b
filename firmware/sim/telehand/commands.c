/* The virtual TeleHand's control protocol (firmware/sim/README.md has the table). */
#include <inttypes.h>
#include <stdio.h>
#include <string.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

#define reply(c, ...) sim_ctrl_reply(&g.ctrl, (c), __VA_ARGS__)

static int parse_channel(const char* s, int* ch) {
  uint64_t v = 0;
  if (sim_parse_u64(s, ADC_CHANNELS - 1, &v) != 0) {
    return -1;
  }
  *ch = (int)v;
  return 0;
}

static int parse_mv(const char* s, uint16_t* mv) {
  uint64_t v = 0;
  if (sim_parse_u64(s, MV_MAX, &v) != 0) {
    return -1;
  }
  *mv = (uint16_t)v;
  return 0;
}

/* "at <sim_us>" at argv[i], if present: the absolute cycle; else now. */
static int parse_at(int argc, char** argv, int i, uint64_t* cycle) {
  *cycle = 0;
  if (i == argc) {
    return 0;
  }
  uint64_t us = 0;
  if (i + 2 != argc || strcmp(argv[i], "at") != 0 || sim_parse_u64(argv[i + 1], UINT64_MAX / SIM_FREQ, &us) != 0) {
    return -1;
  }
  *cycle = us_to_cycles(us);
  return 0;
}

static int hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

static void cmd_eeprom(sim_ctrl_client_t* c, int argc, char** argv) {
  if (argc >= 2 && strcmp(argv[1], "read") == 0) {
    uint64_t addr = 0, len = 0;
    if (argc != 4 || sim_parse_u64(argv[2], EEPROM_BYTES - 1, &addr) != 0 ||
        sim_parse_u64(argv[3], EEPROM_BYTES, &len) != 0 || len == 0 || addr + len > EEPROM_BYTES) {
      reply(c, "err usage: eeprom read <addr> <len> (inside %d bytes)", EEPROM_BYTES);
      return;
    }
    uint8_t buf[EEPROM_BYTES];
    char hex[2 * EEPROM_BYTES + 1];
    if (eeprom_get((uint16_t)addr, buf, (uint32_t)len) != 0) {
      reply(c, "err eeprom read failed");
      return;
    }
    for (uint64_t i = 0; i < len; ++i) {
      snprintf(hex + 2 * i, 3, "%02x", buf[i]);
    }
    hex[2 * len] = '\0';
    reply(c, "ok %s", hex);
  } else if (argc >= 2 && strcmp(argv[1], "write") == 0) {
    uint64_t addr = 0;
    const size_t hlen = argc == 4 ? strlen(argv[3]) : 0;
    if (argc != 4 || sim_parse_u64(argv[2], EEPROM_BYTES - 1, &addr) != 0 || hlen == 0 || hlen % 2 != 0 ||
        addr + hlen / 2 > EEPROM_BYTES) {
      reply(c, "err usage: eeprom write <addr> <hex bytes> (inside %d bytes)", EEPROM_BYTES);
      return;
    }
    uint8_t buf[EEPROM_BYTES];
    for (size_t i = 0; i < hlen / 2; ++i) {
      const int hi = hexval(argv[3][2 * i]);
      const int lo = hexval(argv[3][2 * i + 1]);
      if (hi < 0 || lo < 0) {
        reply(c, "err bad hex");
        return;
      }
      buf[i] = (uint8_t)(hi << 4 | lo);
    }
    if (eeprom_set((uint16_t)addr, buf, (uint32_t)(hlen / 2)) != 0) {
      reply(c, "err eeprom write failed");
      return;
    }
    reply(c, "ok");
  } else if (argc == 2 && strcmp(argv[1], "erase") == 0) {
    eeprom_erase();
    reply(c, "ok");
  } else if (argc == 2 && strcmp(argv[1], "save") == 0) {
    if (g.eeprom_path == NULL) {
      reply(c, "err no --eeprom file");
    } else if (eeprom_save() != 0) {
      reply(c, "err cannot write %s", g.eeprom_path);
    } else {
      reply(c, "ok");
    }
  } else {
    reply(c, "err usage: eeprom read <addr> <len> | write <addr> <hex> | erase | save");
  }
}

static void cmd_stats(sim_ctrl_client_t* c) {
  const uart_port_t* u0 = &g.uart[0];
  const uart_port_t* u1 = &g.uart[1];
  const sim_port_t* p0 = &u0->port;
  const sim_port_t* p1 = &u1->port;
  const uint64_t drops = p0->drops_overflow + p1->drops_overflow;
  const double wall = sim_wall_now() - g.wall_start;
  reply(c,
        "stats uart0_tx=%" PRIu64 " uart1_tx=%" PRIu64 " uart0_rx=%" PRIu64 " uart1_rx=%" PRIu64
        " drops=%" PRIu64 " uart0_drops=%" PRIu64 " uart1_drops=%" PRIu64 " uart0_nopeer=%" PRIu64
        " uart1_nopeer=%" PRIu64 " uart0_rx_queued=%zu uart1_rx_queued=%zu uart0_rx_held=%" PRIu64
        " uart1_rx_held=%" PRIu64 " sim_us=%" PRIu64 " cycles=%" PRIu64
        " wall_s=%.3f speed=%.3f max_speed=%.3f rt_lag_events=%" PRIu64 " rt_lag_s=%.3f resets=%" PRIu64
        " adc_conversions=%" PRIu64 " adc_lost=%" PRIu64 " mode=%s",
        u0->tx_bytes, u1->tx_bytes, u0->rx_bytes, u1->rx_bytes, drops, p0->drops_overflow, p1->drops_overflow,
        p0->drops_nopeer, p1->drops_nopeer, p0->in.len, p1->in.len, u0->rx_held, u1->rx_held,
        cycles_to_us(now_cycles()), now_cycles(), wall, speed_x(), max_speed_x(), g.pace.lag_events, g.pace.lag_s,
        g.resets, g.adc_conversions, g.adc_lost,
        g.mode == MODE_REALTIME ? "realtime" : g.mode == MODE_FAST ? "fast" : "lockstep");
}

/* "run <us>": returns 1 while the reply waits for the simulated time to pass. */
static int cmd_run(sim_ctrl_client_t* c, int argc, char** argv) {
  uint64_t us = 0;
  if (argc != 2 || sim_parse_u64(argv[1], UINT64_MAX / SIM_FREQ / 2, &us) != 0) {
    reply(c, "err usage: run <us>");
    return 0;
  }
  if (g.mode == MODE_LOCKSTEP) {
    if (g.lock_clock < now_cycles() && now_cycles() - g.lock_clock >= us_to_cycles(1)) {
      g.lock_clock = now_cycles(); /* e.g. after a reset moved time */
    }
    g.lock_clock += us_to_cycles(us);
    g.run_target = g.lock_clock;
  } else {
    g.run_target = now_cycles() + us_to_cycles(us);
  }
  if (g.run_target <= now_cycles()) {
    reply(c, "ok %" PRIu64, cycles_to_us(now_cycles()));
    return 0;
  }
  g.run_pending = 1;
  return 1;
}

int handle_command(void* ctx, sim_ctrl_client_t* c, char* line) {
  (void)ctx;
  char* argv[24];
  int argc = 0;
  for (char* tok = strtok(line, " \t\r"); tok != NULL && argc < 24; tok = strtok(NULL, " \t\r")) {
    argv[argc++] = tok;
  }
  if (argc == 0) {
    return 0; /* blank lines get no reply */
  }
  sim_trace_flush(&g.trace); /* so that a client that asks something sees the trace so far */
  const char* cmd = argv[0];
  if (strcmp(cmd, "set") == 0) {
    int ch = 0;
    uint16_t mv = 0;
    uint64_t at = 0;
    if (argc < 3 || parse_channel(argv[1], &ch) != 0 || parse_mv(argv[2], &mv) != 0 ||
        parse_at(argc, argv, 3, &at) != 0) {
      reply(c, "err usage: set <ch 0..15> <mv 0..%d> [at <sim_us>]", MV_MAX);
    } else if (schedule_adc(at, ch, mv) != 0) {
      reply(c, "err too many scheduled changes");
    } else {
      reply(c, "ok");
    }
  } else if (strcmp(cmd, "setall") == 0) {
    uint16_t mv[ADC_CHANNELS];
    uint64_t at = 0;
    int bad = argc < 1 + ADC_CHANNELS || parse_at(argc, argv, 1 + ADC_CHANNELS, &at) != 0;
    for (int i = 0; !bad && i < ADC_CHANNELS; ++i) {
      bad = parse_mv(argv[1 + i], &mv[i]) != 0;
    }
    if (bad) {
      reply(c, "err usage: setall <mv0> ... <mv15> [at <sim_us>]");
    } else if (g.n_events + ADC_CHANNELS > MAX_EVENTS && at > now_cycles()) {
      reply(c, "err too many scheduled changes");
    } else {
      for (int i = 0; i < ADC_CHANNELS; ++i) {
        schedule_adc(at, i, mv[i]);
      }
      reply(c, "ok");
    }
  } else if (strcmp(cmd, "get") == 0) {
    int ch = 0;
    if (argc != 2 || parse_channel(argv[1], &ch) != 0) {
      reply(c, "err usage: get <ch 0..15>");
    } else {
      reply(c, "ok %u", (unsigned)g.mv[ch]);
    }
  } else if (strcmp(cmd, "time") == 0) {
    reply(c, "time %" PRIu64 " %" PRIu64, cycles_to_us(now_cycles()), now_cycles());
  } else if (strcmp(cmd, "run") == 0) {
    return cmd_run(c, argc, argv);
  } else if (strcmp(cmd, "reset") == 0) {
    do_reset("control");
    reply(c, "ok %" PRIu64, cycles_to_us(now_cycles()));
  } else if (strcmp(cmd, "eeprom") == 0) {
    cmd_eeprom(c, argc, argv);
  } else if (strcmp(cmd, "stats") == 0) {
    cmd_stats(c);
  } else if (strcmp(cmd, "quit") == 0) {
    reply(c, "ok");
    g.quit = 1;
    return 1; /* nothing after it is handled */
  } else if (strcmp(cmd, "help") == 0) {
    reply(c,
          "ok set <ch> <mv> [at <us>] | setall <mv0..mv15> [at <us>] | get <ch> | time | run <us> | reset | "
          "eeprom read <a> <n>|write <a> <hex>|erase|save | stats | quit");
  } else {
    reply(c, "err unknown command '%s' (try help)", cmd);
  }
  return 0;
}

/* The simavr core of the virtual TeleHand: loading the ELF, resets (ours and the
 * firmware's) with time kept monotonic, hooks on IO register writes, running a slice. */
#include <errno.h>
#include <string.h>

#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_io.h>

#include "common/sim_util.h"
#include "common/simavr_log.h"
#include "telehand/telehand_sim.h"

sim_t g;

/* ------------------------------------------------------------------------- */
/* Reset tracking                                                             */

/* Harness-side state of the peripherals goes back to power-on; simavr's reset has
 * dropped every cycle timer. Queued host bytes stay queued. */
static void harness_reset_state(void) {
  adc_reset_state();
  for (int i = 0; i < 2; ++i) {
    uart_reset_state(&g.uart[i]);
  }
}

/* Installed as avr->reset, which avr_reset() calls (control "reset" and the firmware's
 * own resets, e.g. the watchdog). */
static void on_core_reset(avr_t* avr) {
  if (g.orig_reset != NULL) {
    g.orig_reset(avr);
  }
  g.reset_seen = 1;
  harness_reset_state();
}

/* After avr_reset (ours or the firmware's), called with the cycle count the core had
 * just before: keeps simulated time monotonic whether or not simavr zeroes
 * avr->cycle, and traces the reset. */
static void after_reset(avr_cycle_count_t cycle_before) {
  g.reset_seen = 0;
  if (g.avr->cycle < cycle_before) {
    g.cycle_base += cycle_before - g.avr->cycle;
  }
  g.resets++;
  for (int i = 0; i < 2; ++i) {
    g.uart[i].last_stop = now_cycles();
  }
  sim_trace_line(&g.trace, now_cycles(), "reset %s", g.reset_cause != NULL ? g.reset_cause : "internal");
  g.reset_cause = NULL;
}

void do_reset(const char* cause) {
  const avr_cycle_count_t before = g.avr->cycle;
  g.reset_cause = cause;
  avr_reset(g.avr);
  if (!g.reset_seen) {
    harness_reset_state();
  }
  after_reset(before);
}

/* ------------------------------------------------------------------------- */
/* IO write wrappers                                                          */

static void wrapped_write(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param) {
  write_wrap_t* w = (write_wrap_t*)param;
  if (w->orig != NULL) {
    w->orig(avr, addr, v, w->orig_param);
  } else {
    avr_core_watch_write(avr, addr, v);
  }
  w->after(addr, v);
}

void wrap_write(uint16_t addr, void (*after)(uint16_t, uint8_t)) {
  if (addr < 0x20 || addr >= 0x100 || g.wrap[addr].after != NULL) {
    return;
  }
  const avr_io_addr_t io = (avr_io_addr_t)AVR_DATA_TO_IO(addr);
  g.wrap[addr].orig = g.avr->io[io].w.c;
  g.wrap[addr].orig_param = g.avr->io[io].w.param;
  g.wrap[addr].after = after;
  g.avr->io[io].w.c = wrapped_write;
  g.avr->io[io].w.param = &g.wrap[addr];
}

avr_io_t* find_io(const char* kind, char name) {
  for (avr_io_t* port = g.avr->io_port; port != NULL; port = port->next) {
    if (port->kind != NULL && strcmp(port->kind, kind) == 0) {
      if (strcmp(kind, "uart") != 0 || ((avr_uart_t*)port)->name == name) {
        return port;
      }
    }
  }
  return NULL;
}

/* ------------------------------------------------------------------------- */
/* Running                                                                    */

static avr_cycle_count_t slice_end_timer(struct avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)avr;
  (void)when;
  (void)param;
  return 0; /* only there so that a sleeping core wakes up at the slice end */
}

int run_until(uint64_t stop) {
  avr_t* avr = g.avr;
  if (stop <= now_cycles()) {
    return cpu_Running;
  }
  const double t0 = sim_wall_now();
  const uint64_t c0 = now_cycles();
  uint64_t stop_rel = stop - g.cycle_base;
  avr_cycle_timer_register(avr, stop_rel - avr->cycle, slice_end_timer, &g);
  int state = avr->state;
  while (avr->cycle < stop_rel) {
    const avr_cycle_count_t before = avr->cycle;
    state = avr_run(avr);
    if (g.reset_seen) {
      after_reset(before);
      stop_rel = stop - g.cycle_base;
      avr_cycle_timer_register(avr, stop_rel > avr->cycle ? stop_rel - avr->cycle : 1, slice_end_timer, &g);
    }
    if (state == cpu_Done || state == cpu_Crashed) {
      break;
    }
  }
  g.busy_s += sim_wall_now() - t0;
  g.busy_cycles += now_cycles() - c0;
  return state;
}

double speed_x(void) {
  const double wall = sim_wall_now() - g.wall_start;
  return wall > 0.0 ? ((double)now_cycles() / (double)g.freq) / wall : 0.0;
}

double max_speed_x(void) {
  return g.busy_s > 0.0 ? ((double)g.busy_cycles / (double)g.freq) / g.busy_s : 0.0;
}

/* ------------------------------------------------------------------------- */
/* Setup                                                                      */

static void noop_sleep(avr_t* avr, avr_cycle_count_t how_long) {
  (void)avr;
  (void)how_long;
}

/* simavr 1.6 crashes on ELF files for other machines: check the header first. */
static void check_elf_header(const char* path) {
  FILE* f = fopen(path, "rb");
  if (f == NULL) {
    sim_die("cannot read ELF '%s': %s", path, strerror(errno));
  }
  unsigned char h[20];
  const size_t n = fread(h, 1, sizeof h, f);
  fclose(f);
  if (n != sizeof h || memcmp(h, "\x7f" "ELF", 4) != 0) {
    sim_die("'%s' is not an ELF file", path);
  }
  const unsigned machine = (unsigned)h[18] | ((unsigned)h[19] << 8); /* e_machine, little endian */
  if (h[4] != 1 /* ELFCLASS32 */ || h[5] != 1 /* ELFDATA2LSB */ || machine != 83 /* EM_AVR */) {
    sim_die("'%s' is not an AVR ELF (class %u, data %u, machine %u; AVR is 1, 1, 83)", path, h[4], h[5], machine);
  }
}

void setup_core(void) {
  simavr_log_install();
  static elf_firmware_t fw; /* large; not on the stack */
  memset(&fw, 0, sizeof fw);
  check_elf_header(g.elf_path);
  if (elf_read_firmware(g.elf_path, &fw) != 0 || fw.flash == NULL || fw.flashsize == 0) {
    sim_die("cannot load ELF '%s' (not an AVR ELF with code?)", g.elf_path);
  }
  if (fw.mmcu[0] != '\0' && strcmp(fw.mmcu, SIM_MCU) != 0) {
    sim_die("ELF '%s' is built for '%s'; the TeleHand is an %s", g.elf_path, fw.mmcu, SIM_MCU);
  }
  snprintf(fw.mmcu, sizeof fw.mmcu, "%s", SIM_MCU);
  if (fw.frequency == 0) {
    fw.frequency = SIM_FREQ;
  }
  fw.vcc = fw.avcc = fw.aref = SIM_SUPPLY_MV;
  if (fw.eesize > 0 && g.verbose) {
    sim_info("the ELF's .eeprom section (%u bytes) is ignored, as by a normal upload", (unsigned)fw.eesize);
  }
  g.avr = avr_make_mcu_by_name(fw.mmcu);
  if (g.avr == NULL) {
    sim_die("simavr does not know MCU '%s'", fw.mmcu);
  }
  if (avr_init(g.avr) != 0) {
    sim_die("avr_init failed");
  }
  g.avr->log = g.verbose ? LOG_WARNING : LOG_ERROR;
  avr_load_firmware(g.avr, &fw);
  g.freq = g.avr->frequency;
  if (g.freq != SIM_FREQ) {
    sim_info("the ELF asks for %u Hz; the TeleHand runs at %u Hz", (unsigned)g.freq, SIM_FREQ);
  }
  /* We pace time ourselves; simavr's usleep() on sleep would only slow fast mode. */
  g.avr->sleep = noop_sleep;
  g.orig_reset = g.avr->reset;
  g.avr->reset = on_core_reset;
}

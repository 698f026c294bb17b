/*
 * avr_test_runner: run an ATmega2560 test image in simavr and turn its result
 * into a process exit status.
 *
 *   avr_test_runner [--timeout-s S] firmware.elf
 *
 * UART0 output is copied to stdout as it arrives. The firmware ends the run by
 * printing a line "EXIT <n>" (n = 0..255), which becomes the exit status; see
 * firmware/test/targets/avr/main.cpp. Exit status 2, with a message on stderr,
 * means the run went wrong: the ELF did not load, the core crashed, the
 * firmware stopped without an EXIT line, or S simulated seconds (default 60)
 * passed first. simavr's own log lines go to stderr, prefixed "simavr: ".
 */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_irq.h>

#include "common/simavr_log.h"

#define RUNNER_MCU "atmega2560"
#define RUNNER_FREQ 16000000u
#define RUNNER_FAIL 2

typedef struct {
  char line[128];
  size_t len;
  int exit_code; /* -1 until an "EXIT <n>" line is seen */
} uart_capture_t;

static void on_uart_byte(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  uart_capture_t* cap = (uart_capture_t*)param;
  const char c = (char)(value & 0xFFu);
  fputc(c, stdout);
  if (c == '\n') {
    fflush(stdout);
    cap->line[cap->len] = '\0';
    if (cap->len > 0 && cap->line[cap->len - 1] == '\r') {
      cap->line[cap->len - 1] = '\0';
    }
    unsigned n = 0;
    char tail = '\0';
    if (cap->exit_code < 0 && sscanf(cap->line, "EXIT %u%c", &n, &tail) == 1 && n <= 255u) {
      cap->exit_code = (int)n;
    }
    cap->len = 0;
  } else if (cap->len + 1 < sizeof cap->line) {
    cap->line[cap->len++] = c;
  }
}

/* True when the core sits on "rjmp .-2" with interrupts off: nothing can ever
 * happen again (avr-libc's exit(), or main returned). */
static int halted_forever(const avr_t* avr) {
  if (avr->sreg[S_I] || avr->pc + 1 > avr->flashend) {
    return 0;
  }
  const uint16_t op = (uint16_t)(avr->flash[avr->pc] | (avr->flash[avr->pc + 1] << 8));
  return op == 0xCFFFu;
}

static void usage(const char* argv0) {
  fprintf(stderr, "usage: %s [--timeout-s S] firmware.elf\n", argv0);
}

static double seconds_since(const struct timespec* t0) {
  struct timespec t1;
  clock_gettime(CLOCK_MONOTONIC, &t1);
  return (double)(t1.tv_sec - t0->tv_sec) + (double)(t1.tv_nsec - t0->tv_nsec) * 1e-9;
}

int main(int argc, char** argv) {
  double timeout_s = 60.0;
  const char* elf_path = NULL;
  for (int i = 1; i < argc; ++i) {
    if (strcmp(argv[i], "--timeout-s") == 0 && i + 1 < argc) {
      char* end = NULL;
      errno = 0;
      timeout_s = strtod(argv[++i], &end);
      if (errno != 0 || end == argv[i] || *end != '\0' || !(timeout_s > 0.0)) {
        fprintf(stderr, "avr_test_runner: bad --timeout-s value '%s'\n", argv[i]);
        return RUNNER_FAIL;
      }
    } else if (strcmp(argv[i], "-h") == 0 || strcmp(argv[i], "--help") == 0) {
      usage(argv[0]);
      return 0;
    } else if (argv[i][0] == '-' || elf_path != NULL) {
      usage(argv[0]);
      return RUNNER_FAIL;
    } else {
      elf_path = argv[i];
    }
  }
  if (elf_path == NULL) {
    usage(argv[0]);
    return RUNNER_FAIL;
  }

  simavr_log_install();

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf_path, &fw) != 0) {
    fprintf(stderr, "avr_test_runner: cannot load ELF '%s'\n", elf_path);
    return RUNNER_FAIL;
  }
  /* The image may name its chip in a .mmcu section; otherwise: Mega 2560. */
  if (fw.mmcu[0] == '\0') {
    snprintf(fw.mmcu, sizeof fw.mmcu, "%s", RUNNER_MCU);
  }
  if (fw.frequency == 0) {
    fw.frequency = RUNNER_FREQ;
  }
  if (fw.vcc == 0) fw.vcc = 5000;
  if (fw.avcc == 0) fw.avcc = 5000;
  if (fw.aref == 0) fw.aref = 5000;

  avr_t* avr = avr_make_mcu_by_name(fw.mmcu);
  if (avr == NULL) {
    fprintf(stderr, "avr_test_runner: simavr does not know MCU '%s'\n", fw.mmcu);
    return RUNNER_FAIL;
  }
  avr_init(avr);
  avr->log = LOG_ERROR;
  avr_load_firmware(avr, &fw);

  /* No usleep() on UART status polls (it would run far below real time), and
   * no simavr echo of UART lines: we print the bytes ourselves. */
  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);

  uart_capture_t cap;
  memset(&cap, 0, sizeof cap);
  cap.exit_code = -1;
  avr_irq_t* tx = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT);
  if (tx == NULL) {
    fprintf(stderr, "avr_test_runner: '%s' has no UART0\n", fw.mmcu);
    return RUNNER_FAIL;
  }
  avr_irq_register_notify(tx, on_uart_byte, &cap);

  const avr_cycle_count_t limit = (avr_cycle_count_t)(timeout_s * (double)avr->frequency);
  struct timespec t0;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  int state = cpu_Running;
  while (cap.exit_code < 0 && avr->cycle < limit) {
    state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed || halted_forever(avr)) {
      break;
    }
  }
  fflush(stdout);

  const double sim_s = (double)avr->cycle / (double)avr->frequency;
  const double wall_s = seconds_since(&t0);
  int rc = cap.exit_code;
  if (rc < 0) {
    if (state == cpu_Crashed) {
      fprintf(stderr, "avr_test_runner: CRASH: the core crashed at PC 0x%05x after %.3f simulated s\n",
              (unsigned)avr->pc, sim_s);
    } else if (halted_forever(avr)) {
      fprintf(stderr,
              "avr_test_runner: the firmware halted at PC 0x%05x (exit() or return from main) "
              "without an 'EXIT <n>' line\n",
              (unsigned)avr->pc);
    } else if (state == cpu_Done) {
      fprintf(stderr, "avr_test_runner: the firmware stopped at PC 0x%05x without an 'EXIT <n>' line\n",
              (unsigned)avr->pc);
    } else {
      fprintf(stderr, "avr_test_runner: TIMEOUT: no 'EXIT <n>' line within %.1f simulated s (PC 0x%05x)\n",
              timeout_s, (unsigned)avr->pc);
    }
    rc = RUNNER_FAIL;
  }
  fprintf(stderr, "avr_test_runner: %s, exit %d, %.3f simulated s in %.3f s wall (%.1fx real time)\n",
          elf_path, rc, sim_s, wall_s, wall_s > 0.0 ? sim_s / wall_s : 0.0);
  avr_terminate(avr);
  return rc;
}

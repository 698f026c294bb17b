/* The virtual TeleHand's state and the calls between its parts (firmware/sim/README.md
 * is the reference; main.c has the summary):
 *   core.c      the simavr core: ELF loading, resets, IO write hooks, running a slice
 *   uart.c      the UARTs: frame time, the receiver on a simulated wire, the ports
 *   adc.c       the ADC data registers from our own 16-channel table, scheduled changes
 *   eeprom.c    the EEPROM image and its file
 *   commands.c  the control protocol
 *   loop.c      the event loop: IO, pacing per mode, runs
 *   main.c      arguments, setup, the banner, the end
 * Ports, the control channel, the trace and realtime pacing are firmware/sim/common's. */
#ifndef TILDE_TELEHAND_SIM_H
#define TILDE_TELEHAND_SIM_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <avr_adc.h>
#include <avr_uart.h>
#include <sim_avr.h>

#include "common/sim_ctrl.h"
#include "common/sim_pace.h"
#include "common/sim_port.h"
#include "common/sim_trace.h"

#define SIM_MCU "atmega2560"
#define SIM_FREQ 16000000u
#define SIM_SUPPLY_MV 5000u

#define EXIT_CRASH 2
#define EXIT_HALTED 3

#define ADC_CHANNELS 16
#define MV_MAX 5500 /* absolute maximum rating: VCC + 0.5 V */
#define EEPROM_BYTES 4096
#define MAX_EVENTS 8192
#define TRACE_FLUSH_S 0.25

/* Slice lengths, in microseconds of simulated time: the simulation stops at least this
 * often to move UART bytes and serve the control channel. */
#define SLICE_RT_US 50u      /* realtime: smallest step after a wait */
#define SLICE_MAX_US 250u    /* longest step (fast, lockstep, realtime catching up) */
#define RT_MAX_LAG_US 20000u /* realtime: further behind than this, give the time up */

typedef enum { MODE_REALTIME, MODE_FAST, MODE_LOCKSTEP } sim_mode_t;

typedef struct {
  int index;      /* 0 or 1 */
  char label[8];  /* "UART0" */
  sim_port_t port; /* host side: port.out firmware -> host, port.in host bytes not yet on the wire */
  avr_uart_t* uart; /* simavr's UART */
  /* The receiver, modelled here (see uart.c): the chip's two-byte receive buffer, and
   * the wire that fills it one frame time per byte. */
  uint8_t rbuf[2];
  int rn;
  uint64_t last_stop; /* simulated cycle of the last stop bit received */
  int wire_busy;      /* a byte is on the wire (timer armed) */
  int held;           /* buffer full: the next byte waits for a UDR read */
  int rxen;           /* RXEN as last seen */
  uint64_t tx_bytes, rx_bytes, rx_held;
} uart_port_t;

typedef struct {
  uint64_t cycle;
  uint16_t mv;
  uint8_t ch;
} adc_event_t;

/* Write-handler wrapper: calls what was registered before, then our hook. */
typedef struct {
  avr_io_write_t orig;
  void* orig_param;
  void (*after)(uint16_t addr, uint8_t v);
} write_wrap_t;

typedef struct {
  avr_t* avr;
  uint32_t freq;
  sim_mode_t mode;
  int verbose;
  int trace_wall; /* a `wall` line per run slice: host CLOCK_MONOTONIC around it */
  int simavr_uart_timing;
  const char* elf_path;

  /* Simulated time: cycle_base + avr->cycle, kept monotonic across resets. */
  uint64_t cycle_base;
  int reset_seen;          /* set by the avr->reset hook */
  const char* reset_cause; /* for the trace: "control" or "internal" */
  void (*orig_reset)(avr_t* avr);
  uint64_t resets;

  uart_port_t uart[2];

  /* ADC */
  avr_adc_t* adc;
  uint16_t mv[ADC_CHANNELS];
  int sample_pending;   /* a conversion is running; its sample is in sample_code */
  uint16_t sample_code; /* 10-bit result of the running conversion, right adjusted */
  uint16_t result_code; /* what the ADC data register holds */
  int result_locked;    /* ADCL was read, ADCH not yet */
  uint64_t adc_conversions, adc_lost;
  adc_event_t events[MAX_EVENTS];
  size_t n_events; /* sorted by cycle */
  write_wrap_t wrap[0x100];

  /* EEPROM */
  const char* eeprom_path;

  /* Control */
  sim_ctrl_t ctrl;
  int run_pending;
  uint64_t run_target;
  uint64_t lock_clock; /* lockstep: the exact cycle that runs add up to */
  int quit;

  /* Pacing and statistics */
  double wall_start;
  sim_pace_t pace;      /* realtime */
  double busy_s;        /* wall time spent inside avr_run */
  uint64_t busy_cycles; /* cycles simulated during busy_s */
  uint64_t limit_cycles; /* --seconds; 0 = none */

  /* Trace */
  sim_trace_t trace;
  double trace_next_flush;

  FILE* out; /* the real stdout: port lines, READY, stdin-mode replies */
} sim_t;

extern sim_t g;

static inline uint64_t now_cycles(void) { return g.cycle_base + g.avr->cycle; }
static inline uint64_t us_to_cycles(uint64_t us) { return us * g.freq / 1000000u; }
static inline uint64_t cycles_to_us(uint64_t c) { return c * 1000000u / g.freq; }

/* core.c */
void setup_core(void);
void wrap_write(uint16_t addr, void (*after)(uint16_t, uint8_t));
avr_io_t* find_io(const char* kind, char name);
void do_reset(const char* cause);
int run_until(uint64_t stop);
double speed_x(void);
double max_speed_x(void);

/* uart.c */
void uart_attach(uart_port_t* u);
void uart_open(uart_port_t* u);
void uart_print(const uart_port_t* u);
void uart_feed(uart_port_t* u);
void uart_reset_state(uart_port_t* u);

/* adc.c */
void adc_attach(void);
void adc_reset_state(void);
int schedule_adc(uint64_t cycle, int ch, uint16_t mv);
void apply_due_events(void);

/* eeprom.c */
int eeprom_get(uint16_t addr, uint8_t* buf, uint32_t len);
int eeprom_set(uint16_t addr, uint8_t* buf, uint32_t len);
void eeprom_erase(void);
void eeprom_load(void);
int eeprom_save(void);

/* commands.c: one control line; nonzero holds the lines that follow (run, quit). */
int handle_command(void* ctx, sim_ctrl_client_t* c, char* line);

/* loop.c */
int main_loop(void);

#endif

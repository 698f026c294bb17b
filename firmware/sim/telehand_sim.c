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
 * are served here (simavr keeps only ADC0..7 and samples the input and the mux
 * when ADCL is read, not when the conversion starts); the UART receiver is
 * modelled here (simavr lets a polling reader take two bytes per frame); the
 * UART frame time is recomputed from the real frame format (simavr always
 * counts 11 bits per frame).
 *
 * Exit status: 0 normal end (quit, SIGINT/SIGTERM, --seconds reached), 1 bad
 * arguments or setup failure (ELF load, ports), 2 the core crashed, 3 the
 * firmware stopped for good (sleep with interrupts off).
 */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_adc.h>
#include <avr_eeprom.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_interrupts.h>
#include <sim_io.h>
#include <sim_irq.h>

#define SIM_MCU "atmega2560"
#define SIM_FREQ 16000000u
#define SIM_SUPPLY_MV 5000u

#define EXIT_SETUP 1
#define EXIT_CRASH 2
#define EXIT_HALTED 3

#define ADC_CHANNELS 16
#define MV_MAX 5500 /* absolute maximum rating: VCC + 0.5 V */
#define EEPROM_BYTES 4096
#define TX_RING_BYTES (1u << 20) /* firmware -> host, per UART */
#define RX_RING_BYTES (1u << 16) /* host -> firmware, per UART */
#define MAX_CTRL_CLIENTS 8
#define CTRL_LINE_MAX 16384
#define MAX_EVENTS 8192
#define TRACE_BUF_BYTES (1u << 20)
#define PEER_PROBE_S 0.010 /* how often a pty without a peer is checked */
#define TRACE_FLUSH_S 0.25

/* Slice lengths, in microseconds of simulated time: the simulation stops at
 * least this often to move UART bytes and serve the control channel. */
#define SLICE_RT_US 50u    /* realtime: smallest step after a wait */
#define SLICE_MAX_US 250u  /* longest step (fast, lockstep, realtime catching up) */
#define RT_MAX_LAG_US 20000u /* realtime: further behind than this, give the time up */

/* ATmega2560 ADC registers (datasheet 26.8). */
#define REG_ADCL 0x78
#define REG_ADCH 0x79
#define REG_ADCSRA 0x7A
#define REG_ADCSRB 0x7B
#define REG_ADMUX 0x7C
#define ADCSRA_ADSC 0x40
#define ADCSRA_ADEN 0x80
#define ADCSRB_MUX5 0x08
#define ADMUX_ADLAR 0x20

typedef enum { MODE_REALTIME, MODE_FAST, MODE_LOCKSTEP } sim_mode_t;
typedef enum { PORT_PTY, PORT_TCP, PORT_STDIN } port_kind_t;

typedef struct {
  uint8_t* buf;
  size_t cap;
  size_t head; /* index of the oldest byte */
  size_t len;
} ring_t;

typedef struct {
  int index; /* 0 or 1 */
  port_kind_t kind;
  uint16_t tcp_port;
  int fd;        /* pty master, or the connected TCP client; -1 when none */
  int listen_fd; /* TCP only */
  char pty_name[128];
  int peer;             /* 1 while someone has the other end open */
  double next_probe;    /* pty without peer: next check (wall s) */
  int want_write;       /* the last write hit EAGAIN */
  ring_t tx;        /* firmware -> host */
  ring_t rx;        /* host -> firmware: bytes not yet on the wire */
  avr_uart_t* uart; /* simavr's UART */
  /* Receiver, modelled here (see uart_rx_wire): the chip's two-byte receive
   * buffer, and the wire that fills it one frame time per byte. */
  uint8_t rbuf[2];
  int rn;
  uint64_t last_stop; /* simulated cycle of the last stop bit received */
  int wire_busy;      /* a byte is on the wire (timer armed) */
  int held;           /* buffer full: the next byte waits for a UDR read */
  int rxen;           /* RXEN as last seen */
  uint64_t tx_bytes, rx_bytes, drops_overflow, drops_nopeer, connects, rx_held;
} uart_port_t;

typedef struct {
  int fd;
  int out_fd; /* where replies go (== fd for TCP, stdout for stdin mode) */
  char buf[CTRL_LINE_MAX];
  size_t len;
  int discard; /* an over-long line is being skipped */
} ctrl_client_t;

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
  int reset_seen;            /* set by the avr->reset hook */
  const char* reset_cause;   /* for the trace: "control" or "internal" */
  void (*orig_reset)(avr_t* avr);
  uint64_t resets;

  uart_port_t uart[2];

  /* ADC */
  avr_adc_t* adc;
  uint16_t mv[ADC_CHANNELS];
  int sample_pending;      /* a conversion is running; its sample is in sample_code */
  uint16_t sample_code;    /* 10-bit result of the running conversion, right adjusted */
  uint16_t result_code;    /* what the ADC data register holds */
  int result_locked;       /* ADCL was read, ADCH not yet */
  uint64_t adc_conversions, adc_lost;
  adc_event_t events[MAX_EVENTS];
  size_t n_events; /* sorted by cycle */
  write_wrap_t wrap[0x100];

  /* EEPROM */
  const char* eeprom_path;

  /* Control */
  port_kind_t ctrl_kind;
  uint16_t ctrl_port;
  int ctrl_listen_fd;
  ctrl_client_t* clients[MAX_CTRL_CLIENTS];
  int run_pending;
  ctrl_client_t* run_client;
  uint64_t run_target;
  uint64_t lock_clock; /* lockstep: the exact cycle that runs add up to */
  int quit;
  int stdin_eof; /* --control stdin: EOF seen */

  /* Pacing and statistics */
  double wall_start;
  double rt_wall0;
  uint64_t rt_cycle0;
  double busy_s;        /* wall time spent inside avr_run */
  uint64_t busy_cycles; /* cycles simulated during busy_s */
  uint64_t rt_lag_events;
  double rt_lag_s;
  uint64_t limit_cycles; /* --seconds; 0 = none */

  /* Trace */
  FILE* trace;
  char* trace_buf;
  size_t trace_len;
  double trace_next_flush;

  FILE* out; /* the real stdout: port lines, READY, stdin-mode replies */
} sim_t;

static sim_t g;
static volatile sig_atomic_t g_signal;

/* ------------------------------------------------------------------------- */
/* Small helpers                                                              */

static void vinfo(const char* fmt, va_list ap) {
  fputs("telehand_sim: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
}

static void info(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vinfo(fmt, ap);
  va_end(ap);
}

static void die(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vinfo(fmt, ap);
  va_end(ap);
  exit(EXIT_SETUP);
}

static double wall_now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static uint64_t now_cycles(void) { return g.cycle_base + g.avr->cycle; }

static uint64_t us_to_cycles(uint64_t us) { return us * g.freq / 1000000u; }

static uint64_t cycles_to_us(uint64_t c) { return c * 1000000u / g.freq; }

static int set_nonblock(int fd) {
  const int fl = fcntl(fd, F_GETFL);
  return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

static int parse_u64(const char* s, uint64_t max, uint64_t* out) {
  if (s == NULL || *s == '\0') {
    return -1;
  }
  char* end = NULL;
  errno = 0;
  const unsigned long long v = strtoull(s, &end, 0);
  if (errno != 0 || end == s || *end != '\0' || s[0] == '-' || v > max) {
    return -1;
  }
  *out = (uint64_t)v;
  return 0;
}

/* ------------------------------------------------------------------------- */
/* Ring buffer                                                                */

static void ring_init(ring_t* r, size_t cap) {
  r->buf = malloc(cap);
  if (r->buf == NULL) {
    die("out of memory");
  }
  r->cap = cap;
  r->head = 0;
  r->len = 0;
}

static int ring_push(ring_t* r, uint8_t b) {
  if (r->len == r->cap) {
    return 0;
  }
  r->buf[(r->head + r->len) % r->cap] = b;
  r->len++;
  return 1;
}

static uint8_t ring_pop(ring_t* r) {
  const uint8_t b = r->buf[r->head];
  r->head = (r->head + 1) % r->cap;
  r->len--;
  return b;
}

/* Longest run of stored bytes starting at the head. */
static size_t ring_contig(const ring_t* r) {
  const size_t to_end = r->cap - r->head;
  return r->len < to_end ? r->len : to_end;
}

/* Longest run of free space after the tail. */
static size_t ring_free_contig(const ring_t* r, uint8_t** at) {
  const size_t tail = (r->head + r->len) % r->cap;
  const size_t space = r->cap - r->len;
  const size_t to_end = r->cap - tail;
  *at = r->buf + tail;
  return space < to_end ? space : to_end;
}

static void ring_consume(ring_t* r, size_t n) {
  r->head = (r->head + n) % r->cap;
  r->len -= n;
}

/* ------------------------------------------------------------------------- */
/* Trace: "<cycle> <event> ..." lines, buffered                              */

static void trace_flush(void) {
  if (g.trace != NULL && g.trace_len > 0) {
    if (fwrite(g.trace_buf, 1, g.trace_len, g.trace) != g.trace_len) {
      info("trace write failed: %s", strerror(errno));
    }
    fflush(g.trace);
  }
  g.trace_len = 0;
}

static char* put_u64(char* p, uint64_t v) {
  char tmp[24];
  int n = 0;
  do {
    tmp[n++] = (char)('0' + v % 10u);
    v /= 10u;
  } while (v != 0);
  while (n > 0) {
    *p++ = tmp[--n];
  }
  return p;
}

static char* trace_reserve(size_t n) {
  if (g.trace_len + n > TRACE_BUF_BYTES) {
    trace_flush();
  }
  return g.trace_buf + g.trace_len;
}

static void trace_byte_at(uint64_t cycle, const char* ev, uint8_t b) {
  static const char hex[] = "0123456789abcdef";
  if (g.trace == NULL) {
    return;
  }
  char* const start = trace_reserve(64);
  char* p = put_u64(start, cycle);
  *p++ = ' ';
  while (*ev != '\0') {
    *p++ = *ev++;
  }
  *p++ = ' ';
  *p++ = hex[b >> 4];
  *p++ = hex[b & 15u];
  *p++ = '\n';
  g.trace_len += (size_t)(p - start);
}

static void trace_wall_line(uint64_t cycle, uint64_t ns0, uint64_t ns1) {
  if (g.trace == NULL) {
    return;
  }
  char* const start = trace_reserve(80);
  char* p = put_u64(start, cycle);
  memcpy(p, " wall ", 6);
  p = put_u64(p + 6, ns0);
  *p++ = ' ';
  p = put_u64(p, ns1);
  *p++ = '\n';
  g.trace_len += (size_t)(p - start);
}

static void trace_line(const char* fmt, ...) {
  if (g.trace == NULL) {
    return;
  }
  char* const start = trace_reserve(512);
  char* p = put_u64(start, now_cycles());
  *p++ = ' ';
  va_list ap;
  va_start(ap, fmt);
  const int n = vsnprintf(p, 500, fmt, ap);
  va_end(ap);
  if (n < 0) {
    return;
  }
  p += n < 499 ? n : 499;
  *p++ = '\n';
  g.trace_len += (size_t)(p - start);
}

/* ------------------------------------------------------------------------- */
/* simavr logging                                                             */

static void sim_logger(avr_t* avr, const int level, const char* format, va_list ap) {
  const int max_level = avr != NULL ? avr->log : LOG_ERROR;
  if (level > max_level) {
    return;
  }
  fputs("simavr: ", stderr);
  vfprintf(stderr, format, ap);
}

/* ------------------------------------------------------------------------- */
/* Reset tracking                                                             */

static void harness_reset_state(void) {
  /* Harness-side state of the peripherals goes back to power-on; simavr's
   * reset has dropped every cycle timer. Queued host bytes stay queued. */
  g.sample_pending = 0;
  g.result_code = 0;
  g.result_locked = 0;
  for (int i = 0; i < 2; ++i) {
    uart_port_t* u = &g.uart[i];
    u->rn = 0;
    u->wire_busy = 0;
    u->held = 0;
    u->rxen = 0;
  }
}

/* Installed as avr->reset, which avr_reset() calls (control "reset" and the
 * firmware's own resets, e.g. the watchdog). */
static void on_core_reset(avr_t* avr) {
  if (g.orig_reset != NULL) {
    g.orig_reset(avr);
  }
  g.reset_seen = 1;
  harness_reset_state();
}

/* After avr_reset (ours or the firmware's), called with the cycle count the
 * core had just before: keeps simulated time monotonic whether or not simavr
 * zeroes avr->cycle, and traces the reset. */
static void after_reset(avr_cycle_count_t cycle_before) {
  g.reset_seen = 0;
  if (g.avr->cycle < cycle_before) {
    g.cycle_base += cycle_before - g.avr->cycle;
  }
  g.resets++;
  for (int i = 0; i < 2; ++i) {
    g.uart[i].last_stop = now_cycles();
  }
  trace_line("reset %s", g.reset_cause != NULL ? g.reset_cause : "internal");
  g.reset_cause = NULL;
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

static void wrap_write(uint16_t addr, void (*after)(uint16_t, uint8_t)) {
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

/* ------------------------------------------------------------------------- */
/* UARTs                                                                      */

/* simavr 1.6 takes 1 start + data + 1 parity + stop bits per frame, parity or
 * not: 11 bit times for 8N1. Recompute the frame time from the registers
 * whenever the firmware writes one of them. */
static void uart_fix_timing(uart_port_t* u) {
  avr_t* avr = g.avr;
  avr_uart_t* p = u->uart;
  if (g.simavr_uart_timing || p == NULL) {
    return;
  }
  const uint32_t ubrr = (uint32_t)avr->data[p->ubrrl.reg] | ((uint32_t)(avr->data[p->ubrrh.reg] & 0x0Fu) << 8);
  const uint32_t ucsz = (uint32_t)avr_regbit_get(avr, p->ucsz) | ((uint32_t)avr_regbit_get(avr, p->ucsz2) << 2);
  static const uint32_t databits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
  const uint32_t parity = (avr->data[p->r_ucsrc] & 0x30u) != 0 ? 1u : 0u; /* UPMn1:0 */
  const uint32_t stop = 1u + avr_regbit_get(avr, p->usbs);
  const uint32_t bits = 1u + databits[ucsz & 7u] + parity + stop;
  const uint32_t per_bit = (avr_regbit_get(avr, p->u2x) ? 8u : 16u) * (ubrr + 1u);
  p->cycles_per_byte = (avr_cycle_count_t)bits * per_bit;
}

static void uart_rxen_changed(uart_port_t* u);

static void uart_reg_written(uint16_t addr, uint8_t v) {
  (void)v;
  for (int i = 0; i < 2; ++i) {
    avr_uart_t* p = g.uart[i].uart;
    if (p != NULL && (addr == p->r_ucsra || addr == p->r_ucsrb || addr == p->r_ucsrc || addr == p->ubrrl.reg ||
                      addr == p->ubrrh.reg)) {
      uart_fix_timing(&g.uart[i]);
      uart_rxen_changed(&g.uart[i]);
    }
  }
}

/* The receiver. simavr 1.6 hands the firmware bytes from a 64-byte FIFO with
 * RXC raised every frame time, but lets a polling reader take two bytes per
 * frame (twice the wire rate), and makes a byte pushed into an empty FIFO
 * visible a frame late. So the harness owns UDRn reads: host bytes go onto a
 * "wire" that delivers one stop bit per frame time (cycles_per_byte) into the
 * chip's two-byte receive buffer, raising RXC as the hardware does. Where the
 * chip would overrun (buffer full when the next stop bit arrives), the byte is
 * held instead and goes in at the next UDR read: nothing is lost, and nothing
 * arrives faster than the baud rate allows. */
static avr_cycle_count_t uart_rx_wire(struct avr_t* avr, avr_cycle_count_t when, void* param) {
  uart_port_t* u = (uart_port_t*)param;
  avr_uart_t* p = u->uart;
  u->wire_busy = 0;
  if (!u->rxen || u->rx.len == 0) {
    return 0; /* receiver off (bytes stay queued) or nothing to send */
  }
  if (u->rn == 2) {
    u->held = 1; /* the chip would overrun here; hold the byte instead */
    u->rx_held++;
    return 0;
  }
  const uint8_t b = ring_pop(&u->rx);
  u->rbuf[u->rn++] = b;
  u->rx_bytes++;
  u->last_stop = g.cycle_base + when;
  trace_byte_at(u->last_stop, u->index == 0 ? "rx0" : "rx1", b);
  avr_raise_interrupt(avr, &p->rxc); /* sets RXCn; interrupt if RXCIEn */
  if (u->rx.len == 0) {
    return 0;
  }
  u->wire_busy = 1;
  return when + p->cycles_per_byte; /* the next stop bit */
}

/* Put the next queued byte on the wire; its stop bit comes at `at` (absolute
 * simulated cycles), no earlier than now. */
static void uart_rx_arm(uart_port_t* u, uint64_t at) {
  const uint64_t now = now_cycles();
  u->wire_busy = 1;
  avr_cycle_timer_register(g.avr, at > now ? at - now : 1, uart_rx_wire, u);
}

/* New host bytes, or the receiver switched on: start the wire if idle. */
static void uart_feed(uart_port_t* u) {
  if (u->uart == NULL || u->wire_busy || u->held || !u->rxen || u->rx.len == 0) {
    return;
  }
  const uint64_t now = now_cycles();
  const uint64_t start = u->last_stop > now ? u->last_stop : now; /* start bit */
  uart_rx_arm(u, start + u->uart->cycles_per_byte);
}

static uint8_t uart_udr_read(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  uart_port_t* u = (uart_port_t*)param;
  avr_uart_t* p = u->uart;
  if (u->rn == 0) {
    return avr->data[addr]; /* nothing received: the old value */
  }
  const uint8_t v = u->rbuf[0];
  u->rbuf[0] = u->rbuf[1];
  u->rn--;
  avr->data[addr] = v;
  if (u->rn == 0) {
    avr_clear_interrupt(avr, &p->rxc);
    avr_regbit_clear(avr, p->rxc.raised); /* RXC is sticky in simavr: clear it here */
  } else {
    avr_raise_interrupt(avr, &p->rxc); /* the RX interrupt is level triggered */
  }
  if (u->held) { /* the held byte moves in now */
    u->held = 0;
    uart_rx_arm(u, now_cycles());
  }
  return v;
}

/* UCSRnB written: track RXEN (turning it off flushes the receive buffer). */
static void uart_rxen_changed(uart_port_t* u) {
  const int rxen = avr_regbit_get(g.avr, u->uart->rxen) != 0;
  if (rxen == u->rxen) {
    return;
  }
  u->rxen = rxen;
  if (!rxen) {
    u->rn = 0;
    u->held = 0;
    avr_cycle_timer_cancel(g.avr, uart_rx_wire, u);
    u->wire_busy = 0;
    avr_clear_interrupt(g.avr, &u->uart->rxc);
    avr_regbit_clear(g.avr, u->uart->rxc.raised);
  } else {
    uart_feed(u);
  }
}

static void on_uart_tx(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  uart_port_t* u = (uart_port_t*)param;
  const uint8_t b = (uint8_t)(value & 0xFFu);
  u->tx_bytes++;
  trace_byte_at(now_cycles(), u->index == 0 ? "tx0" : "tx1", b);
  if (!u->peer) {
    u->drops_nopeer++;
  } else if (!ring_push(&u->tx, b)) {
    u->drops_overflow++;
  }
}

static avr_io_t* find_io(const char* kind, char name) {
  for (avr_io_t* port = g.avr->io_port; port != NULL; port = port->next) {
    if (port->kind != NULL && strcmp(port->kind, kind) == 0) {
      if (strcmp(kind, "uart") != 0 || ((avr_uart_t*)port)->name == name) {
        return port;
      }
    }
  }
  return NULL;
}

static void uart_attach(uart_port_t* u) {
  avr_t* avr = g.avr;
  const char name = (char)('0' + u->index);
  u->uart = (avr_uart_t*)find_io("uart", name);
  if (u->uart == NULL) {
    die("simavr's %s has no UART%c", SIM_MCU, name);
  }
  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(name), &flags);
  flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(name), &flags);

  avr_irq_t* out = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUTPUT);
  avr_irq_register_notify(out, on_uart_tx, u);

  avr_uart_t* p = u->uart;
  avr->io[AVR_DATA_TO_IO(p->r_udr)].r.c = uart_udr_read; /* the receiver is ours */
  avr->io[AVR_DATA_TO_IO(p->r_udr)].r.param = u;
  wrap_write(p->r_ucsra, uart_reg_written);
  wrap_write(p->r_ucsrb, uart_reg_written);
  wrap_write(p->r_ucsrc, uart_reg_written);
  wrap_write(p->ubrrl.reg, uart_reg_written);
  wrap_write(p->ubrrh.reg, uart_reg_written);
}

static void raw_mode(int fd) {
  struct termios t;
  if (tcgetattr(fd, &t) != 0) {
    die("tcgetattr: %s", strerror(errno));
  }
  t.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF);
  t.c_oflag &= ~(tcflag_t)OPOST;
  t.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
  t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB);
  t.c_cflag |= CS8 | CLOCAL | CREAD;
  t.c_cc[VMIN] = 1;
  t.c_cc[VTIME] = 0;
  if (tcsetattr(fd, TCSANOW, &t) != 0) {
    die("tcsetattr: %s", strerror(errno));
  }
}

static int tcp_listen(uint16_t port, uint16_t* bound) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) {
    die("socket: %s", strerror(errno));
  }
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  struct sockaddr_in a;
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (bind(fd, (struct sockaddr*)&a, sizeof a) != 0) {
    die("cannot bind 127.0.0.1:%u: %s", (unsigned)port, strerror(errno));
  }
  if (listen(fd, 4) != 0) {
    die("listen: %s", strerror(errno));
  }
  socklen_t len = sizeof a;
  getsockname(fd, (struct sockaddr*)&a, &len);
  *bound = ntohs(a.sin_port);
  set_nonblock(fd);
  return fd;
}

static void uart_open(uart_port_t* u) {
  ring_init(&u->tx, TX_RING_BYTES);
  ring_init(&u->rx, RX_RING_BYTES);
  u->fd = -1;
  u->listen_fd = -1;
  if (u->kind == PORT_PTY) {
    const int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0) {
      die("cannot create a pty for UART%d: %s", u->index, strerror(errno));
    }
    const char* name = ptsname(m);
    if (name == NULL) {
      die("ptsname: %s", strerror(errno));
    }
    snprintf(u->pty_name, sizeof u->pty_name, "%s", name);
    /* Raw mode sticks to the pty across reopenings. Opening and closing the
     * slave once also puts the master into its hang-up state (POLLHUP, EIO)
     * until someone opens the slave: a never-opened slave shows nothing. */
    const int s = open(u->pty_name, O_RDWR | O_NOCTTY);
    if (s < 0) {
      die("cannot open %s: %s", u->pty_name, strerror(errno));
    }
    raw_mode(s);
    close(s);
    set_nonblock(m);
    u->fd = m;
    u->peer = 0;
    u->next_probe = 0.0;
  } else {
    u->listen_fd = tcp_listen(u->tcp_port, &u->tcp_port);
  }
}

static void uart_print(const uart_port_t* u) {
  if (u->kind == PORT_PTY) {
    fprintf(g.out, "UART%d %s\n", u->index, u->pty_name);
  } else {
    fprintf(g.out, "UART%d tcp:127.0.0.1:%u\n", u->index, (unsigned)u->tcp_port);
  }
}

static void uart_lost_peer(uart_port_t* u) {
  u->peer = 0;
  u->want_write = 0;
  u->drops_nopeer += u->tx.len;
  ring_consume(&u->tx, u->tx.len);
  if (u->kind == PORT_PTY) {
    tcflush(u->fd, TCIOFLUSH); /* nothing stale for the next one to open it */
    u->next_probe = wall_now() + PEER_PROBE_S;
  } else {
    close(u->fd);
    u->fd = -1;
  }
  if (g.verbose) {
    info("UART%d: peer gone", u->index);
  }
}

/* pty: the slave is open when the master does not report a hang-up. Checked
 * every PEER_PROBE_S while idle, and (force) before every slice. */
static void uart_probe_peer(uart_port_t* u, double wall, int force) {
  if (u->kind != PORT_PTY || u->peer || (!force && wall < u->next_probe)) {
    return;
  }
  struct pollfd pf = {.fd = u->fd, .events = POLLIN, .revents = 0};
  if (poll(&pf, 1, 0) >= 0 && !(pf.revents & POLLHUP)) {
    u->peer = 1;
    u->connects++;
    if (g.verbose) {
      info("UART%d: peer connected", u->index);
    }
  } else {
    u->next_probe = (force ? wall_now() : wall) + PEER_PROBE_S;
  }
}

static void uart_read(uart_port_t* u) {
  while (u->fd >= 0 && u->rx.len < u->rx.cap) {
    uint8_t* at = NULL;
    const size_t room = ring_free_contig(&u->rx, &at);
    const ssize_t n = read(u->fd, at, room);
    if (n > 0) {
      u->rx.len += (size_t)n;
      if (!u->peer) { /* data can only come from an open slave */
        u->peer = 1;
        u->connects++;
      }
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return;
    }
    if (n < 0 && errno == EINTR) {
      continue;
    }
    /* pty: EIO once the slave is closed; TCP: 0 (EOF) or an error. */
    uart_lost_peer(u);
    return;
  }
}

static void uart_write(uart_port_t* u) {
  u->want_write = 0;
  while (u->peer && u->fd >= 0 && u->tx.len > 0) {
    const size_t n = ring_contig(&u->tx);
    const ssize_t w = u->kind == PORT_TCP ? send(u->fd, u->tx.buf + u->tx.head, n, MSG_NOSIGNAL)
                                          : write(u->fd, u->tx.buf + u->tx.head, n);
    if (w > 0) {
      ring_consume(&u->tx, (size_t)w);
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      u->want_write = 1;
      return;
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else {
      uart_lost_peer(u);
      return;
    }
  }
}

static void uart_accept(uart_port_t* u) {
  const int fd = accept(u->listen_fd, NULL, NULL);
  if (fd < 0) {
    return;
  }
  if (u->fd >= 0) { /* the newest connection wins */
    close(u->fd);
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  set_nonblock(fd);
  u->fd = fd;
  u->peer = 1;
  u->want_write = 0;
  u->connects++;
}

/* ------------------------------------------------------------------------- */
/* ADC: the data registers are served here from our own 16-channel table       */

static uint16_t clamp_code(int64_t v, int64_t lo, int64_t hi) {
  return (uint16_t)(v < lo ? lo : v > hi ? hi : v);
}

/* The 10-bit result a conversion started now would produce (two's complement
 * for the differential channels), from ADMUX, ADCSRB and the voltage table. */
static uint16_t adc_convert_now(void) {
  avr_t* avr = g.avr;
  const uint8_t admux = avr->data[REG_ADMUX];
  const uint8_t adcsrb = avr->data[REG_ADCSRB];
  const uint32_t refs_mv[4] = {avr->aref, avr->avcc, 1100, 2560}; /* REFS1:0 */
  const uint32_t vref = refs_mv[admux >> 6];
  if (vref == 0) {
    return 0;
  }
  const unsigned muxi = (admux & 0x1Fu) | ((adcsrb & ADCSRB_MUX5) ? 0x20u : 0u);
  int ch = -1;
  if (muxi < 8u) {
    ch = (int)muxi;
  } else if (muxi >= 0x20u && muxi < 0x28u) {
    ch = 8 + (int)(muxi - 0x20u);
  }
  if (ch >= 0) { /* single ended: ADC = Vin * 1024 / Vref (datasheet 26.7) */
    return clamp_code((int64_t)g.mv[ch] * 1024 / vref, 0, 1023);
  }
  if (muxi == 0x1Eu) { /* 1.1 V bandgap */
    return clamp_code((int64_t)1100 * 1024 / vref, 0, 1023);
  }
  if (muxi == 0x1Fu) { /* 0 V (GND) */
    return 0;
  }
  /* Differential: ADC = (Vpos - Vneg) * gain * 512 / Vref, two's complement. */
  if (g.adc != NULL && muxi < 64u) {
    avr_adc_mux_t m = g.adc->muxmode[muxi];
    if (m.kind == ADC_MUX_DIFF && m.src < ADC_CHANNELS && m.diff < ADC_CHANNELS) {
      const int64_t gain = m.gain != 0 ? (int64_t)m.gain : 1;
      const int64_t d = ((int64_t)g.mv[m.src] - (int64_t)g.mv[m.diff]) * gain * 512 / (int64_t)vref;
      return (uint16_t)(clamp_code(d + 512, 0, 1023) - 512) & 0x3FFu;
    }
  }
  return 0;
}

/* The conversion finished: its sample goes into the data register unless the
 * firmware read ADCL and not yet ADCH (then the result is lost, as on the chip). */
static void adc_complete(void) {
  if (!g.sample_pending) {
    return;
  }
  g.sample_pending = 0;
  if (g.result_locked) {
    g.adc_lost++;
    return;
  }
  g.result_code = g.sample_code;
  g.adc_conversions++;
}

/* ADC_IRQ_OUT_TRIGGER: simavr starts a conversion. Sample and hold now. */
static void on_adc_start(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)value;
  (void)param;
  /* A new conversion can only start once the previous one is over. */
  adc_complete();
  g.sample_code = adc_convert_now();
  g.sample_pending = 1;
}

/* The ADC interrupt flag is raised: the conversion is complete. */
static void on_adc_done(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  if (value != 0) {
    adc_complete();
  }
}

static void adc_present(void) {
  avr_t* avr = g.avr;
  uint16_t v = g.result_code & 0x3FFu;
  if (avr->data[REG_ADMUX] & ADMUX_ADLAR) {
    v = (uint16_t)(v << 6);
  }
  avr->data[REG_ADCL] = (uint8_t)(v & 0xFFu);
  avr->data[REG_ADCH] = (uint8_t)(v >> 8);
}

/* If the completion notice was missed (simavr does not raise an interrupt
 * that is still pending), a finished conversion shows as ADSC clear. */
static void adc_catch_up(void) {
  if (g.sample_pending && !(g.avr->data[REG_ADCSRA] & ADCSRA_ADSC)) {
    adc_complete();
  }
}

static uint8_t adc_read_l(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  (void)param;
  adc_catch_up();
  adc_present();
  g.result_locked = 1; /* until ADCH is read */
  return avr->data[addr];
}

static uint8_t adc_read_h(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  (void)param;
  if (!g.result_locked) { /* ADCH alone (8-bit, ADLAR) is a valid read */
    adc_catch_up();
  }
  adc_present();
  g.result_locked = 0;
  return avr->data[addr];
}

static void adc_attach(void) {
  avr_t* avr = g.avr;
  g.adc = (avr_adc_t*)find_io("adc", 0);
  if (g.adc == NULL) {
    die("simavr's %s has no ADC", SIM_MCU);
  }
  if (g.adc->r_adcl != REG_ADCL || g.adc->r_adch != REG_ADCH || g.adc->r_admux != REG_ADMUX ||
      g.adc->r_adcsra != REG_ADCSRA) {
    die("simavr's ADC registers are not where the ATmega2560 has them");
  }
  avr->io[AVR_DATA_TO_IO(REG_ADCL)].r.c = adc_read_l;
  avr->io[AVR_DATA_TO_IO(REG_ADCL)].r.param = &g;
  avr->io[AVR_DATA_TO_IO(REG_ADCH)].r.c = adc_read_h;
  avr->io[AVR_DATA_TO_IO(REG_ADCH)].r.param = &g;

  avr_irq_t* start = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER);
  start->flags &= ~(uint8_t)IRQ_FLAG_FILTERED; /* same mux twice is two conversions */
  avr_irq_register_notify(start, on_adc_start, &g);
  avr_irq_t* done = &g.adc->adc.irq[AVR_INT_IRQ_PENDING];
  done->flags &= ~(uint8_t)IRQ_FLAG_FILTERED;
  avr_irq_register_notify(done, on_adc_done, &g);
}

static void adc_set(int ch, uint16_t mv) {
  if (g.mv[ch] != mv) {
    g.mv[ch] = mv;
    trace_line("adc %d %u", ch, (unsigned)mv);
  }
}

static int schedule_adc(uint64_t cycle, int ch, uint16_t mv) {
  if (cycle <= now_cycles()) {
    adc_set(ch, mv);
    return 0;
  }
  if (g.n_events >= MAX_EVENTS) {
    return -1;
  }
  size_t i = g.n_events;
  while (i > 0 && g.events[i - 1].cycle > cycle) { /* stable: same cycle keeps order */
    g.events[i] = g.events[i - 1];
    --i;
  }
  g.events[i].cycle = cycle;
  g.events[i].ch = (uint8_t)ch;
  g.events[i].mv = mv;
  g.n_events++;
  return 0;
}

static void apply_due_events(void) {
  const uint64_t now = now_cycles();
  size_t n = 0;
  while (n < g.n_events && g.events[n].cycle <= now) {
    adc_set(g.events[n].ch, g.events[n].mv);
    ++n;
  }
  if (n > 0) {
    memmove(g.events, g.events + n, (g.n_events - n) * sizeof g.events[0]);
    g.n_events -= n;
  }
}

/* ------------------------------------------------------------------------- */
/* EEPROM                                                                     */

/* simavr 1.6's EEPROM ioctls return -1 even when they worked, so the status
 * says nothing: the range is checked here instead. */
static int eeprom_get(uint16_t addr, uint8_t* buf, uint32_t len) {
  if (len == 0 || (uint32_t)addr + len > EEPROM_BYTES) {
    return -1;
  }
  avr_eeprom_desc_t d = {.ee = buf, .offset = addr, .size = len};
  (void)avr_ioctl(g.avr, AVR_IOCTL_EEPROM_GET, &d);
  return 0;
}

static int eeprom_set(uint16_t addr, uint8_t* buf, uint32_t len) {
  if (len == 0 || (uint32_t)addr + len > EEPROM_BYTES) {
    return -1;
  }
  avr_eeprom_desc_t d = {.ee = buf, .offset = addr, .size = len};
  (void)avr_ioctl(g.avr, AVR_IOCTL_EEPROM_SET, &d);
  return 0;
}

static void eeprom_erase(void) {
  uint8_t ff[EEPROM_BYTES];
  memset(ff, 0xFF, sizeof ff);
  eeprom_set(0, ff, sizeof ff);
}

static void eeprom_load(void) {
  eeprom_erase();
  if (g.eeprom_path == NULL) {
    return;
  }
  FILE* f = fopen(g.eeprom_path, "rb");
  if (f == NULL) {
    if (errno != ENOENT) {
      die("cannot read EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
    }
    info("EEPROM file '%s' does not exist yet: starting erased (0xFF)", g.eeprom_path);
    return;
  }
  uint8_t buf[EEPROM_BYTES];
  memset(buf, 0xFF, sizeof buf);
  const size_t n = fread(buf, 1, sizeof buf, f);
  if (fgetc(f) != EOF) {
    info("EEPROM file '%s' is longer than %d bytes; the rest is ignored", g.eeprom_path, EEPROM_BYTES);
  }
  fclose(f);
  if (n < sizeof buf && g.verbose) {
    info("EEPROM file '%s' has %zu bytes; the rest is erased (0xFF)", g.eeprom_path, n);
  }
  eeprom_set(0, buf, sizeof buf);
}

static int eeprom_save(void) {
  if (g.eeprom_path == NULL) {
    return -1;
  }
  uint8_t buf[EEPROM_BYTES];
  if (eeprom_get(0, buf, sizeof buf) != 0) {
    return -1;
  }
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s.tmp%ld", g.eeprom_path, (long)getpid());
  FILE* f = fopen(tmp, "wb");
  if (f == NULL) {
    info("cannot write EEPROM file '%s': %s", tmp, strerror(errno));
    return -1;
  }
  const size_t n = fwrite(buf, 1, sizeof buf, f);
  if (fclose(f) != 0 || n != sizeof buf || rename(tmp, g.eeprom_path) != 0) {
    info("cannot write EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
    unlink(tmp);
    return -1;
  }
  return 0;
}

/* ------------------------------------------------------------------------- */
/* Running                                                                    */

static avr_cycle_count_t slice_end_timer(struct avr_t* avr, avr_cycle_count_t when, void* param) {
  (void)avr;
  (void)when;
  (void)param;
  return 0; /* only there so that a sleeping core wakes up at the slice end */
}

static void do_reset(const char* cause) {
  const avr_cycle_count_t before = g.avr->cycle;
  g.reset_cause = cause;
  avr_reset(g.avr);
  if (!g.reset_seen) {
    harness_reset_state();
  }
  after_reset(before);
}

/* Run the core until simulated time reaches stop (absolute cycles). */
static int run_until(uint64_t stop) {
  avr_t* avr = g.avr;
  if (stop <= now_cycles()) {
    return cpu_Running;
  }
  const double t0 = wall_now();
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
  g.busy_s += wall_now() - t0;
  g.busy_cycles += now_cycles() - c0;
  return state;
}

static double speed_x(void) {
  const double wall = wall_now() - g.wall_start;
  return wall > 0.0 ? ((double)now_cycles() / (double)g.freq) / wall : 0.0;
}

static double max_speed_x(void) {
  return g.busy_s > 0.0 ? ((double)g.busy_cycles / (double)g.freq) / g.busy_s : 0.0;
}

/* ------------------------------------------------------------------------- */
/* Control channel                                                            */

static void reply(ctrl_client_t* c, const char* fmt, ...) {
  char line[CTRL_LINE_MAX];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(line, sizeof line - 1, fmt, ap);
  va_end(ap);
  if (n < 0) {
    return;
  }
  if ((size_t)n > sizeof line - 2) {
    n = (int)(sizeof line - 2);
  }
  line[n++] = '\n';
  size_t off = 0;
  while (off < (size_t)n) {
    const ssize_t w = g.ctrl_kind == PORT_STDIN ? write(c->out_fd, line + off, (size_t)n - off)
                                                : send(c->out_fd, line + off, (size_t)n - off, MSG_NOSIGNAL);
    if (w > 0) {
      off += (size_t)w;
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      struct pollfd pf = {.fd = c->out_fd, .events = POLLOUT, .revents = 0};
      poll(&pf, 1, 100);
    } else {
      return; /* the client went away; its read side will notice */
    }
  }
}

static int parse_channel(const char* s, int* ch) {
  uint64_t v = 0;
  if (parse_u64(s, ADC_CHANNELS - 1, &v) != 0) {
    return -1;
  }
  *ch = (int)v;
  return 0;
}

static int parse_mv(const char* s, uint16_t* mv) {
  uint64_t v = 0;
  if (parse_u64(s, MV_MAX, &v) != 0) {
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
  if (i + 2 != argc || strcmp(argv[i], "at") != 0 || parse_u64(argv[i + 1], UINT64_MAX / SIM_FREQ, &us) != 0) {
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

static void cmd_eeprom(ctrl_client_t* c, int argc, char** argv) {
  if (argc >= 2 && strcmp(argv[1], "read") == 0) {
    uint64_t addr = 0, len = 0;
    if (argc != 4 || parse_u64(argv[2], EEPROM_BYTES - 1, &addr) != 0 ||
        parse_u64(argv[3], EEPROM_BYTES, &len) != 0 || len == 0 || addr + len > EEPROM_BYTES) {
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
    if (argc != 4 || parse_u64(argv[2], EEPROM_BYTES - 1, &addr) != 0 || hlen == 0 || hlen % 2 != 0 ||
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

static void cmd_stats(ctrl_client_t* c) {
  const uart_port_t* u0 = &g.uart[0];
  const uart_port_t* u1 = &g.uart[1];
  const uint64_t drops = u0->drops_overflow + u1->drops_overflow;
  const double wall = wall_now() - g.wall_start;
  reply(c,
        "stats uart0_tx=%" PRIu64 " uart1_tx=%" PRIu64 " uart0_rx=%" PRIu64 " uart1_rx=%" PRIu64
        " drops=%" PRIu64 " uart0_drops=%" PRIu64 " uart1_drops=%" PRIu64 " uart0_nopeer=%" PRIu64
        " uart1_nopeer=%" PRIu64 " uart0_rx_queued=%zu uart1_rx_queued=%zu uart0_rx_held=%" PRIu64
        " uart1_rx_held=%" PRIu64 " sim_us=%" PRIu64 " cycles=%" PRIu64
        " wall_s=%.3f speed=%.3f max_speed=%.3f rt_lag_events=%" PRIu64 " rt_lag_s=%.3f resets=%" PRIu64
        " adc_conversions=%" PRIu64 " adc_lost=%" PRIu64 " mode=%s",
        u0->tx_bytes, u1->tx_bytes, u0->rx_bytes, u1->rx_bytes, drops, u0->drops_overflow, u1->drops_overflow,
        u0->drops_nopeer, u1->drops_nopeer, u0->rx.len, u1->rx.len, u0->rx_held, u1->rx_held, cycles_to_us(now_cycles()), now_cycles(), wall,
        speed_x(), max_speed_x(), g.rt_lag_events, g.rt_lag_s, g.resets, g.adc_conversions, g.adc_lost,
        g.mode == MODE_REALTIME ? "realtime" : g.mode == MODE_FAST ? "fast" : "lockstep");
}

/* One command line; returns 1 if the reply is deferred (run). */
static int handle_command(ctrl_client_t* c, char* line) {
  char* argv[24];
  int argc = 0;
  for (char* tok = strtok(line, " \t\r"); tok != NULL && argc < 24; tok = strtok(NULL, " \t\r")) {
    argv[argc++] = tok;
  }
  if (argc == 0) {
    return 0; /* blank lines get no reply */
  }
  trace_flush(); /* so that a client that asks something sees the trace so far */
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
    uint64_t us = 0;
    if (argc != 2 || parse_u64(argv[1], UINT64_MAX / SIM_FREQ / 2, &us) != 0) {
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
    g.run_client = c;
    return 1;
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
  } else if (strcmp(cmd, "help") == 0) {
    reply(c,
          "ok set <ch> <mv> [at <us>] | setall <mv0..mv15> [at <us>] | get <ch> | time | run <us> | reset | "
          "eeprom read <a> <n>|write <a> <hex>|erase|save | stats | quit");
  } else {
    reply(c, "err unknown command '%s' (try help)", cmd);
  }
  return 0;
}

/* Handle the complete lines in a client's buffer, unless a run is pending. */
static void client_process(ctrl_client_t* c) {
  while (!g.run_pending && !g.quit) {
    char* nl = memchr(c->buf, '\n', c->len);
    if (nl == NULL) {
      if (c->len == sizeof c->buf) { /* over-long line: reject it, skip to its end */
        if (!c->discard) {
          reply(c, "err line too long");
        }
        c->len = 0;
        c->discard = 1;
      }
      return;
    }
    *nl = '\0';
    const size_t used = (size_t)(nl - c->buf) + 1;
    if (c->discard) {
      c->discard = 0;
    } else {
      handle_command(c, c->buf);
    }
    memmove(c->buf, c->buf + used, c->len - used);
    c->len -= used;
  }
}

static void client_close(int i) {
  ctrl_client_t* c = g.clients[i];
  if (g.run_client == c) {
    g.run_client = NULL; /* the run goes on; nobody waits for the reply */
  }
  if (c->fd != STDIN_FILENO) {
    close(c->fd);
  }
  free(c);
  g.clients[i] = NULL;
}

static ctrl_client_t* client_add(int fd, int out_fd) {
  for (int i = 0; i < MAX_CTRL_CLIENTS; ++i) {
    if (g.clients[i] == NULL) {
      ctrl_client_t* c = calloc(1, sizeof *c);
      if (c == NULL) {
        die("out of memory");
      }
      c->fd = fd;
      c->out_fd = out_fd;
      g.clients[i] = c;
      return c;
    }
  }
  return NULL;
}

static void client_read(int i) {
  ctrl_client_t* c = g.clients[i];
  const ssize_t n = read(c->fd, c->buf + c->len, sizeof c->buf - c->len);
  if (n > 0) {
    c->len += (size_t)n;
    client_process(c);
    return;
  }
  if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
    return;
  }
  if (g.ctrl_kind == PORT_STDIN) {
    g.stdin_eof = 1; /* quit once what it sent is done */
    return;
  }
  client_close(i);
}

static void ctrl_accept(void) {
  const int fd = accept(g.ctrl_listen_fd, NULL, NULL);
  if (fd < 0) {
    return;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  if (client_add(fd, fd) == NULL) {
    const char msg[] = "err too many control clients\n";
    if (send(fd, msg, sizeof msg - 1, MSG_NOSIGNAL) < 0) {
      /* nothing to do */
    }
    close(fd);
  }
}

/* ------------------------------------------------------------------------- */
/* Event loop                                                                 */

static void fd_add(int fd, fd_set* set, int* maxfd) {
  if (fd >= 0 && fd < FD_SETSIZE) {
    FD_SET(fd, set);
    if (fd > *maxfd) {
      *maxfd = fd;
    }
  }
}

/* Wait up to timeout_s (negative: no limit) for IO, then serve it. */
static void io_poll(double timeout_s) {
  fd_set rd, wr;
  FD_ZERO(&rd);
  FD_ZERO(&wr);
  int maxfd = -1;
  const double wall = wall_now();
  for (int i = 0; i < 2; ++i) {
    uart_port_t* u = &g.uart[i];
    uart_probe_peer(u, wall, 0);
    if (u->kind == PORT_PTY && !u->peer) {
      const double left = u->next_probe - wall;
      if (timeout_s < 0.0 || left < timeout_s) {
        timeout_s = left > 0.0 ? left : 0.0;
      }
    }
    if (u->listen_fd >= 0) {
      fd_add(u->listen_fd, &rd, &maxfd);
    }
    if (u->fd >= 0 && u->peer && u->rx.len < u->rx.cap) {
      fd_add(u->fd, &rd, &maxfd);
    }
    if (u->fd >= 0 && u->peer && u->want_write) {
      fd_add(u->fd, &wr, &maxfd);
    }
  }
  if (g.ctrl_listen_fd >= 0) {
    fd_add(g.ctrl_listen_fd, &rd, &maxfd);
  }
  for (int i = 0; i < MAX_CTRL_CLIENTS; ++i) {
    if (g.clients[i] != NULL && g.clients[i]->len < sizeof g.clients[i]->buf && !g.stdin_eof) {
      fd_add(g.clients[i]->fd, &rd, &maxfd);
    }
  }
  if (g.trace != NULL && g.trace_len > 0) {
    const double left = g.trace_next_flush - wall;
    if (timeout_s < 0.0 || left < timeout_s) {
      timeout_s = left > 0.0 ? left : 0.0;
    }
  }
  struct timespec ts;
  struct timespec* tsp = NULL;
  if (timeout_s >= 0.0) {
    ts.tv_sec = (time_t)timeout_s;
    ts.tv_nsec = (long)((timeout_s - (double)ts.tv_sec) * 1e9);
    tsp = &ts;
  }
  sigset_t unblocked;
  sigemptyset(&unblocked);
  const int n = pselect(maxfd + 1, &rd, &wr, NULL, tsp, &unblocked);
  if (g.trace != NULL && wall_now() >= g.trace_next_flush) {
    trace_flush();
    g.trace_next_flush = wall_now() + TRACE_FLUSH_S;
  }
  if (n <= 0) {
    return;
  }
  /* UART input first: bytes a client wrote before its "run" go in before it. */
  for (int i = 0; i < 2; ++i) {
    uart_port_t* u = &g.uart[i];
    if (u->listen_fd >= 0 && FD_ISSET(u->listen_fd, &rd)) {
      uart_accept(u);
    } else if (u->fd >= 0 && FD_ISSET(u->fd, &rd)) {
      uart_read(u);
    }
    if (u->fd >= 0 && FD_ISSET(u->fd, &wr)) {
      uart_write(u);
    }
  }
  if (g.ctrl_listen_fd >= 0 && FD_ISSET(g.ctrl_listen_fd, &rd)) {
    ctrl_accept();
  }
  for (int i = 0; i < MAX_CTRL_CLIENTS; ++i) {
    if (g.clients[i] != NULL && FD_ISSET(g.clients[i]->fd, &rd)) {
      client_read(i);
    }
  }
}

static void finish_run_if_due(void) {
  if (g.run_pending && now_cycles() >= g.run_target) {
    g.run_pending = 0;
    trace_flush();
    if (g.run_client != NULL) {
      reply(g.run_client, "ok %" PRIu64, cycles_to_us(now_cycles()));
    }
    g.run_client = NULL;
    for (int i = 0; i < MAX_CTRL_CLIENTS; ++i) {
      if (g.clients[i] != NULL) {
        client_process(g.clients[i]);
      }
    }
  }
}

static int main_loop(void) {
  const uint64_t slice_rt = us_to_cycles(SLICE_RT_US);
  const uint64_t slice_max = us_to_cycles(SLICE_MAX_US);
  const uint64_t max_lag = us_to_cycles(RT_MAX_LAG_US);
  g.rt_wall0 = wall_now();
  g.rt_cycle0 = now_cycles();
  for (;;) {
    if (g_signal || g.quit) {
      return 0;
    }
    const uint64_t now = now_cycles();
    if (g.limit_cycles != 0 && now >= g.limit_cycles) {
      return 0;
    }
    apply_due_events();
    finish_run_if_due();
    if (g.stdin_eof && !g.run_pending) {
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
      const double wall = wall_now();
      uint64_t target = g.rt_cycle0 + (uint64_t)((wall - g.rt_wall0) * (double)g.freq);
      if (target > now + max_lag) { /* cannot keep up: give the lost time up */
        g.rt_lag_events++;
        g.rt_lag_s += (double)(target - now) / (double)g.freq;
        if (g.verbose) {
          info("realtime: %.1f ms behind the wall clock at %.6f simulated s; that time is given up",
               (double)(target - now) * 1e3 / (double)g.freq, (double)now / (double)g.freq);
        }
        g.rt_wall0 = wall;
        g.rt_cycle0 = now;
        target = now;
      }
      /* Run only once a whole slice is due: slices cut to the few cycles that came due
       * while the last one ran cost more in overhead than they simulate, and kept the
       * process spinning on a full core at barely real time. */
      if (target >= now + slice_rt) {
        stop = target < now + slice_max ? target : now + slice_max;
      } else {
        wait_s = (double)(now + slice_rt - target) / (double)g.freq;
      }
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
    if (g_signal || g.quit) {
      return 0;
    }
    if (stop <= now || (g.mode == MODE_LOCKSTEP && !g.run_pending)) {
      continue; /* io_poll may have started a run; recompute */
    }
    for (int i = 0; i < 2; ++i) {
      uart_probe_peer(&g.uart[i], 0.0, 1); /* no output lost to a port opened just now */
      uart_feed(&g.uart[i]);
    }
    const double t0 = g.trace_wall ? wall_now() : 0.0;
    const int state = run_until(stop);
    if (g.trace_wall) { /* what ran from `now` executed between t0 and t1 on the host's clock */
      const double t1 = wall_now();
      trace_wall_line(now, (uint64_t)(t0 * 1e9 + 0.5), (uint64_t)(t1 * 1e9 + 0.5));
    }
    for (int i = 0; i < 2; ++i) {
      uart_write(&g.uart[i]);
    }
    if (state == cpu_Crashed) {
      fprintf(stderr, "telehand_sim: CRASH: the core crashed at PC 0x%05x after %.6f simulated s\n",
              (unsigned)g.avr->pc, (double)now_cycles() / (double)g.freq);
      return EXIT_CRASH;
    }
    if (state == cpu_Done) {
      fprintf(stderr,
              "telehand_sim: the firmware stopped for good at PC 0x%05x after %.6f simulated s "
              "(sleep with interrupts off, or exit())\n",
              (unsigned)g.avr->pc, (double)now_cycles() / (double)g.freq);
      return EXIT_HALTED;
    }
  }
}

/* ------------------------------------------------------------------------- */
/* Setup                                                                      */

static void on_signal(int sig) { g_signal = sig; }

static void usage(FILE* f, const char* argv0) {
  fprintf(f,
          "usage: %s --elf PATH [--uart0 pty|tcp:PORT] [--uart1 pty|tcp:PORT]\n"
          "       [--control tcp:PORT|stdin] [--mode realtime|fast|lockstep] [--eeprom FILE]\n"
          "       [--trace FILE] [--trace-wall] [--seconds S] [--simavr-uart-timing] [--verbose]\n"
          "TCP ports bind 127.0.0.1; port 0 picks a free one. See firmware/sim/README.md.\n",
          argv0);
}

static void parse_port(const char* opt, const char* s, port_kind_t* kind, uint16_t* port, int allow_stdin) {
  uint64_t p = 0;
  if (strcmp(s, "pty") == 0 && !allow_stdin) {
    *kind = PORT_PTY;
  } else if (strcmp(s, "stdin") == 0 && allow_stdin) {
    *kind = PORT_STDIN;
  } else if (strncmp(s, "tcp:", 4) == 0 && parse_u64(s + 4, 65535, &p) == 0) {
    *kind = PORT_TCP;
    *port = (uint16_t)p;
  } else {
    die("bad %s value '%s' (expected %s)", opt, s, allow_stdin ? "tcp:PORT or stdin" : "pty or tcp:PORT");
  }
}

static void parse_args(int argc, char** argv) {
  g.mode = MODE_REALTIME;
  g.uart[0].kind = PORT_PTY;
  g.uart[1].kind = PORT_PTY;
  g.ctrl_kind = PORT_TCP;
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
      die("option '%s' is unknown or needs a value", a);
    } else if (strcmp(a, "--elf") == 0) {
      g.elf_path = argv[++i];
    } else if (strcmp(a, "--uart0") == 0) {
      parse_port(a, argv[++i], &g.uart[0].kind, &g.uart[0].tcp_port, 0);
    } else if (strcmp(a, "--uart1") == 0) {
      parse_port(a, argv[++i], &g.uart[1].kind, &g.uart[1].tcp_port, 0);
    } else if (strcmp(a, "--control") == 0) {
      parse_port(a, argv[++i], &g.ctrl_kind, &g.ctrl_port, 1);
    } else if (strcmp(a, "--mode") == 0) {
      const char* m = argv[++i];
      if (strcmp(m, "realtime") == 0) {
        g.mode = MODE_REALTIME;
      } else if (strcmp(m, "fast") == 0) {
        g.mode = MODE_FAST;
      } else if (strcmp(m, "lockstep") == 0) {
        g.mode = MODE_LOCKSTEP;
      } else {
        die("bad --mode '%s' (realtime, fast or lockstep)", m);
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
        die("bad --seconds value '%s'", argv[i]);
      }
      g.limit_cycles = (uint64_t)(s * (double)SIM_FREQ);
    } else {
      usage(stderr, argv[0]);
      die("unknown option '%s'", a);
    }
  }
  if (g.elf_path == NULL) {
    usage(stderr, argv[0]);
    die("--elf is required");
  }
  if (trace_path != NULL) {
    g.trace = fopen(trace_path, "a");
    if (g.trace == NULL) {
      die("cannot open trace file '%s': %s", trace_path, strerror(errno));
    }
    g.trace_buf = malloc(TRACE_BUF_BYTES);
    if (g.trace_buf == NULL) {
      die("out of memory");
    }
  }
}

static void noop_sleep(avr_t* avr, avr_cycle_count_t how_long) {
  (void)avr;
  (void)how_long;
}

/* simavr 1.6 crashes on ELF files for other machines: check the header first. */
static void check_elf_header(const char* path) {
  FILE* f = fopen(path, "rb");
  if (f == NULL) {
    die("cannot read ELF '%s': %s", path, strerror(errno));
  }
  unsigned char h[20];
  const size_t n = fread(h, 1, sizeof h, f);
  fclose(f);
  if (n != sizeof h || memcmp(h, "\x7f" "ELF", 4) != 0) {
    die("'%s' is not an ELF file", path);
  }
  const unsigned machine = (unsigned)h[18] | ((unsigned)h[19] << 8); /* e_machine, little endian */
  if (h[4] != 1 /* ELFCLASS32 */ || h[5] != 1 /* ELFDATA2LSB */ || machine != 83 /* EM_AVR */) {
    die("'%s' is not an AVR ELF (class %u, data %u, machine %u; AVR is 1, 1, 83)", path, h[4], h[5], machine);
  }
}

static void setup_core(void) {
  avr_global_logger_set(sim_logger);
  static elf_firmware_t fw; /* large; not on the stack */
  memset(&fw, 0, sizeof fw);
  check_elf_header(g.elf_path);
  if (elf_read_firmware(g.elf_path, &fw) != 0 || fw.flash == NULL || fw.flashsize == 0) {
    die("cannot load ELF '%s' (not an AVR ELF with code?)", g.elf_path);
  }
  if (fw.mmcu[0] != '\0' && strcmp(fw.mmcu, SIM_MCU) != 0) {
    die("ELF '%s' is built for '%s'; the TeleHand is an %s", g.elf_path, fw.mmcu, SIM_MCU);
  }
  snprintf(fw.mmcu, sizeof fw.mmcu, "%s", SIM_MCU);
  if (fw.frequency == 0) {
    fw.frequency = SIM_FREQ;
  }
  fw.vcc = fw.avcc = fw.aref = SIM_SUPPLY_MV;
  if (fw.eesize > 0 && g.verbose) {
    info("the ELF's .eeprom section (%u bytes) is ignored, as by a normal upload", (unsigned)fw.eesize);
  }
  g.avr = avr_make_mcu_by_name(fw.mmcu);
  if (g.avr == NULL) {
    die("simavr does not know MCU '%s'", fw.mmcu);
  }
  if (avr_init(g.avr) != 0) {
    die("avr_init failed");
  }
  g.avr->log = g.verbose ? LOG_WARNING : LOG_ERROR;
  avr_load_firmware(g.avr, &fw);
  g.freq = g.avr->frequency;
  if (g.freq != SIM_FREQ) {
    info("the ELF asks for %u Hz; the TeleHand runs at %u Hz", (unsigned)g.freq, SIM_FREQ);
  }
  /* We pace time ourselves; simavr's usleep() on sleep would only slow fast mode. */
  g.avr->sleep = noop_sleep;
  g.orig_reset = g.avr->reset;
  g.avr->reset = on_core_reset;
}

int main(int argc, char** argv) {
  /* simavr prints some notes with printf: keep the real stdout for our lines. */
  const int out_fd = dup(STDOUT_FILENO);
  if (out_fd < 0 || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
    perror("telehand_sim: dup");
    return EXIT_SETUP;
  }
  g.out = fdopen(out_fd, "w");
  if (g.out == NULL) {
    perror("telehand_sim: fdopen");
    return EXIT_SETUP;
  }
  g.ctrl_listen_fd = -1;
  g.uart[0].index = 0;
  g.uart[1].index = 1;
  parse_args(argc, argv);

  sigset_t block;
  sigemptyset(&block);
  sigaddset(&block, SIGINT);
  sigaddset(&block, SIGTERM);
  sigprocmask(SIG_BLOCK, &block, NULL); /* delivered only inside pselect() */
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  signal(SIGPIPE, SIG_IGN);

  setup_core();
  for (int i = 0; i < 2; ++i) {
    uart_attach(&g.uart[i]);
  }
  adc_attach();
  eeprom_load();

  for (int i = 0; i < 2; ++i) {
    uart_open(&g.uart[i]);
  }
  if (g.ctrl_kind == PORT_TCP) {
    g.ctrl_listen_fd = tcp_listen(g.ctrl_port, &g.ctrl_port);
  } else {
    client_add(STDIN_FILENO, out_fd);
  }
  if (g.trace != NULL) {
    trace_line("start freq=%u elf=%s", (unsigned)g.freq, g.elf_path);
  }
  uart_print(&g.uart[0]);
  uart_print(&g.uart[1]);
  if (g.ctrl_kind == PORT_TCP) {
    fprintf(g.out, "CONTROL tcp:127.0.0.1:%u\n", (unsigned)g.ctrl_port);
  } else {
    fprintf(g.out, "CONTROL stdin\n");
  }
  fprintf(g.out, "READY\n");
  fflush(g.out);

  g.wall_start = wall_now();
  g.trace_next_flush = g.wall_start + TRACE_FLUSH_S;
  const int rc = main_loop();

  trace_line("end");
  trace_flush();
  if (g.trace != NULL) {
    fclose(g.trace);
  }
  if (g.eeprom_path != NULL && eeprom_save() != 0) {
    info("EEPROM not saved");
  }
  const double wall = wall_now() - g.wall_start;
  info("%s: %.3f simulated s in %.3f s wall (%.2fx real time; %.2fx while running)%s", g.elf_path,
       (double)now_cycles() / (double)g.freq, wall, speed_x(), max_speed_x(),
       g_signal ? ", stopped by a signal" : "");
  avr_terminate(g.avr);
  return rc;
}

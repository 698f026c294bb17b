// sim_probe: a small ATmega2560 image that exercises firmware/sim/telehand_sim
// (the virtual TeleHand) for sdk/tests/test_telehand_sim.py. Plain avr-libc, no
// Arduino core: the registers are driven directly, so the test checks the
// harness and not a library.
//
// UART0 and UART1 both run at 1 Mbaud (U2X, UBRR = 1), interrupt driven, and
// speak the same line protocol, each on its own (a reply goes back on the
// UART the command came in on). Commands end with '\n':
//   ?          -> "PROBE boot=<n>"             n: boot counter (EEPROM bytes 0..1)
//   A          -> "ADC <c0> ... <c15>"         one timer-started scan, interrupt
//                 driven and pipelined like the TeleHand firmware: the ADC ISR
//                 selects the next channel and starts its conversion *before*
//                 it reads the result of the one that just finished
//   P          -> "ADCP <c0> ... <c15>"        polled single conversions (analogRead style)
//   L          -> "ADCH <h0> ... <h15>"        polled, ADLAR = 1, only ADCH read
//   R<addr>    -> "EE <addr> <value>"          read one EEPROM byte
//   W<addr> <v>-> "OK"                         write one EEPROM byte
//   X<n>       -> "GO", then the next n bytes are echoed back raw, then "DONE".
//                 The echo is polled with that UART's interrupts off: at 1 Mbaud
//                 a byte lasts 160 cycles, too few for an RX and a UDRE interrupt
//                 per byte on both UARTs
//   S          -> "OK", then toggles streaming: every timer scan (1 kHz) prints
//                 its ADC line on both UARTs (a busy firmware, for speed tests)
// At boot it prints "BOOT <n>" on both UARTs after incrementing the counter.
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>

namespace {

constexpr uint8_t kChannels = 16;
constexpr uint8_t kLineMax = 24;
constexpr uint16_t kBootCounterAddr = 0;

struct Ring {  // 256 bytes: the uint8_t indices wrap by themselves
  volatile uint8_t data[256];
  volatile uint8_t head;  // next write
  volatile uint8_t tail;  // next read
};

struct Port {
  Ring rx;
  Ring tx;
  char line[kLineMax];
  uint8_t line_len;
  uint16_t echo_left;
};

Port g_port[2];

volatile uint16_t g_scan[kChannels];
volatile uint8_t g_scan_channel;       // channel being converted by the ISR chain
volatile bool g_scan_busy;
volatile bool g_scan_request;
volatile bool g_scan_done;
bool g_stream;
uint16_t g_boot_count;

// --- UART -------------------------------------------------------------------

volatile uint8_t& ucsrb(uint8_t n) { return n == 0 ? UCSR0B : UCSR1B; }
volatile uint8_t& udr(uint8_t n) { return n == 0 ? UDR0 : UDR1; }

void uart_init() {
  UCSR0A = _BV(U2X0);
  UBRR0 = 1;  // 16 MHz / (8 * 2) = 1 Mbaud
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
  UCSR1A = _BV(U2X1);
  UBRR1 = 1;
  UCSR1C = _BV(UCSZ11) | _BV(UCSZ10);
  UCSR1B = _BV(RXEN1) | _BV(TXEN1) | _BV(RXCIE1);
}

void rx_isr(uint8_t n) {
  Ring& r = g_port[n].rx;
  const uint8_t b = udr(n);
  const uint8_t next = static_cast<uint8_t>(r.head + 1U);
  if (next != r.tail) {  // full: drop (the test would see the loss)
    r.data[r.head] = b;
    r.head = next;
  }
}

void udre_isr(uint8_t n) {
  Ring& t = g_port[n].tx;
  if (t.tail == t.head) {
    ucsrb(n) = static_cast<uint8_t>(ucsrb(n) & ~_BV(UDRIE0));  // same bit in both UARTs
    return;
  }
  udr(n) = t.data[t.tail];
  t.tail = static_cast<uint8_t>(t.tail + 1U);
}

void put(uint8_t n, char c) {
  Ring& t = g_port[n].tx;
  const uint8_t next = static_cast<uint8_t>(t.head + 1U);
  while (next == t.tail) {
  }
  t.data[t.head] = static_cast<uint8_t>(c);
  t.head = next;
  const uint8_t sreg = SREG;
  cli();
  ucsrb(n) = static_cast<uint8_t>(ucsrb(n) | _BV(UDRIE0));
  SREG = sreg;
}

void puts_(uint8_t n, const char* s) {
  while (*s != '\0') {
    put(n, *s++);
  }
}

void put_u(uint8_t n, uint16_t v) {
  char buf[6];
  uint8_t i = 0;
  do {
    buf[i++] = static_cast<char>('0' + v % 10U);
    v = static_cast<uint16_t>(v / 10U);
  } while (v != 0U);
  while (i > 0U) {
    put(n, buf[--i]);
  }
}

bool get(uint8_t n, uint8_t* b) {
  Ring& r = g_port[n].rx;
  if (r.tail == r.head) {
    return false;
  }
  *b = r.data[r.tail];
  r.tail = static_cast<uint8_t>(r.tail + 1U);
  return true;
}

// --- ADC --------------------------------------------------------------------

void adc_select(uint8_t ch, bool left_adjust) {
  constexpr uint8_t kMux5 = _BV(MUX5);
  constexpr uint8_t kAdlar = _BV(ADLAR);
  constexpr uint8_t kAvcc = _BV(REFS0);
  const uint8_t high_bank = (ch & 0x08U) != 0U ? kMux5 : 0U;
  ADCSRB = static_cast<uint8_t>((ADCSRB & static_cast<uint8_t>(~kMux5)) | high_bank);
  ADMUX = static_cast<uint8_t>(kAvcc | (left_adjust ? kAdlar : 0U) | (ch & 0x07U));
}

void adc_init() {
  // Prescaler 32: 500 kHz ADC clock, 26 us per conversion. ADIE is set only
  // while an interrupt-driven scan runs.
  ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS0);
  DIDR0 = 0xFF;
  DIDR2 = 0xFF;
}

uint16_t adc_poll(uint8_t ch) {
  adc_select(ch, false);
  ADCSRA = static_cast<uint8_t>(ADCSRA | _BV(ADSC));
  while ((ADCSRA & _BV(ADSC)) != 0U) {
  }
  const uint8_t lo = ADCL;  // ADCL first: it locks the result until ADCH is read
  const uint8_t hi = ADCH;
  return static_cast<uint16_t>(lo | (hi << 8));
}

uint8_t adc_poll_high(uint8_t ch) {
  adc_select(ch, true);
  ADCSRA = static_cast<uint8_t>(ADCSRA | _BV(ADSC));
  while ((ADCSRA & _BV(ADSC)) != 0U) {
  }
  return ADCH;
}

void scan_start() {
  g_scan_busy = true;
  g_scan_channel = 0;
  adc_select(0, false);
  ADCSRA = static_cast<uint8_t>(ADCSRA | _BV(ADIF) | _BV(ADIE) | _BV(ADSC));
}

// --- raw echo -----------------------------------------------------------------

// Same bit positions in UART0 and UART1.
constexpr uint8_t kRxc = _BV(RXC0);
constexpr uint8_t kUdre = _BV(UDRE0);
constexpr uint8_t kRxcie = _BV(RXCIE0);
constexpr uint8_t kUdrie = _BV(UDRIE0);
constexpr uint8_t kRxReady = kRxc | kUdre;

void echo_done(uint8_t n) {
  g_port[n].echo_left = 0;
  ucsrb(n) = static_cast<uint8_t>(ucsrb(n) | kRxcie);
  puts_(n, "DONE\n");
}

// "X<n>": reply GO, wait until it is out, then take this UART's receiver off
// its interrupt: echo_pump() polls it.
void echo_start(uint8_t n, uint16_t count) {
  puts_(n, "GO\n");
  if (count == 0U) {
    puts_(n, "DONE\n");
    return;
  }
  while ((ucsrb(n) & kUdrie) != 0U) {  // the UDRE ISR switches itself off when done
  }
  ucsrb(n) = static_cast<uint8_t>(ucsrb(n) & ~kRxcie);
  g_port[n].echo_left = count;
}

bool rx_pending(uint8_t n) { return g_port[n].rx.tail != g_port[n].rx.head; }

// The echo, polled, with constant registers: a few dozen cycles per pass for
// both UARTs, well inside the 160 cycles of a byte at 1 Mbaud. Bytes the ISR
// queued before the switch go first. Returns when both are done, or when a
// UART that is not echoing has input to handle.
void echo_pump() {
  uint16_t left0 = g_port[0].echo_left;
  uint16_t left1 = g_port[1].echo_left;
  uint8_t b = 0;
  while (left0 != 0U && rx_pending(0) && (UCSR0A & kUdre) != 0U && get(0, &b)) {
    UDR0 = b;
    --left0;
  }
  while (left1 != 0U && rx_pending(1) && (UCSR1A & kUdre) != 0U && get(1, &b)) {
    UDR1 = b;
    --left1;
  }
  while ((left0 != 0U || left1 != 0U) && !(left0 == 0U && rx_pending(0)) && !(left1 == 0U && rx_pending(1))) {
    if (left0 != 0U && (UCSR0A & kRxReady) == kRxReady) {
      UDR0 = UDR0;
      if (--left0 == 0U) {
        echo_done(0);
      }
    }
    if (left1 != 0U && (UCSR1A & kRxReady) == kRxReady) {
      UDR1 = UDR1;
      if (--left1 == 0U) {
        echo_done(1);
      }
    }
  }
  g_port[0].echo_left = left0;
  g_port[1].echo_left = left1;
}

// --- commands -----------------------------------------------------------------

uint16_t parse_u(const char** s) {
  uint16_t v = 0;
  while (**s == ' ') {
    ++*s;
  }
  while (**s >= '0' && **s <= '9') {
    v = static_cast<uint16_t>(v * 10U + static_cast<uint16_t>(**s - '0'));
    ++*s;
  }
  return v;
}

void print_values(uint8_t n, const char* tag, const uint16_t* v) {
  puts_(n, tag);
  for (uint8_t ch = 0; ch < kChannels; ++ch) {
    put(n, ' ');
    put_u(n, v[ch]);
  }
  put(n, '\n');
}

void print_scan(uint8_t n) {
  uint16_t v[kChannels];
  for (uint8_t ch = 0; ch < kChannels; ++ch) {
    v[ch] = g_scan[ch];
  }
  print_values(n, "ADC", v);
}

void wait_scan() {
  g_scan_done = false;
  g_scan_request = true;
  while (!g_scan_done) {
  }
}

void command(uint8_t n, const char* s) {
  uint16_t v[kChannels];
  const char c = *s++;
  if (c == '?') {
    puts_(n, "PROBE boot=");
    put_u(n, g_boot_count);
    put(n, '\n');
  } else if (c == 'A') {
    wait_scan();
    print_scan(n);
  } else if (c == 'P') {
    for (uint8_t ch = 0; ch < kChannels; ++ch) {
      v[ch] = adc_poll(ch);
    }
    print_values(n, "ADCP", v);
  } else if (c == 'L') {
    for (uint8_t ch = 0; ch < kChannels; ++ch) {
      v[ch] = adc_poll_high(ch);
    }
    print_values(n, "ADCH", v);
  } else if (c == 'R') {
    const uint16_t addr = parse_u(&s);
    puts_(n, "EE ");
    put_u(n, addr);
    put(n, ' ');
    put_u(n, eeprom_read_byte(reinterpret_cast<const uint8_t*>(addr)));
    put(n, '\n');
  } else if (c == 'W') {
    const uint16_t addr = parse_u(&s);
    const uint16_t value = parse_u(&s);
    eeprom_update_byte(reinterpret_cast<uint8_t*>(addr), static_cast<uint8_t>(value));
    puts_(n, "OK\n");
  } else if (c == 'X') {
    echo_start(n, parse_u(&s));
  } else if (c == 'S') {
    g_stream = !g_stream;
    puts_(n, "OK\n");
  } else {
    puts_(n, "ERR\n");
  }
}

void service(uint8_t n) {
  Port& p = g_port[n];
  if (p.echo_left > 0U) {
    return;  // echo_pump()'s
  }
  uint8_t b = 0;
  while (p.echo_left == 0U && get(n, &b)) {
    if (b == '\n') {
      p.line[p.line_len] = '\0';
      if (p.line_len > 0U) {
        command(n, p.line);
      }
      p.line_len = 0;
    } else if (b != '\r' && p.line_len + 1U < kLineMax) {
      p.line[p.line_len++] = static_cast<char>(b);
    }
  }
}

void timer_init() {
  // Timer1 CTC at 1 kHz: 16 MHz / 64 / 250.
  TCCR1A = 0;
  TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10);
  OCR1A = 249;
  TIMSK1 = _BV(OCIE1A);
}

}  // namespace

ISR(USART0_RX_vect) { rx_isr(0); }
ISR(USART1_RX_vect) { rx_isr(1); }
ISR(USART0_UDRE_vect) { udre_isr(0); }
ISR(USART1_UDRE_vect) { udre_isr(1); }

ISR(TIMER1_COMPA_vect) {
  if (!g_scan_busy && (g_scan_request || g_stream)) {
    g_scan_request = false;
    scan_start();
  }
}

ISR(ADC_vect) {
  const uint8_t done = g_scan_channel;
  const uint8_t next = static_cast<uint8_t>(done + 1U);
  if (next < kChannels) {
    adc_select(next, false);
    ADCSRA = static_cast<uint8_t>(ADCSRA | _BV(ADSC));  // next conversion first...
  }
  const uint8_t lo = ADCL;  // ...then the finished result, still in ADCL/ADCH
  const uint8_t hi = ADCH;
  g_scan[done] = static_cast<uint16_t>(lo | (hi << 8));
  g_scan_channel = next;
  if (next >= kChannels) {
    ADCSRA = static_cast<uint8_t>(ADCSRA & ~_BV(ADIE));
    g_scan_busy = false;
    g_scan_done = true;
  }
}

int main() {
  uint16_t boots = eeprom_read_word(reinterpret_cast<const uint16_t*>(kBootCounterAddr));
  boots = boots == 0xFFFFU ? 1U : static_cast<uint16_t>(boots + 1U);
  eeprom_update_word(reinterpret_cast<uint16_t*>(kBootCounterAddr), boots);
  g_boot_count = boots;

  uart_init();
  adc_init();
  timer_init();
  sei();
  for (uint8_t n = 0; n < 2; ++n) {
    puts_(n, "BOOT ");
    put_u(n, g_boot_count);
    put(n, '\n');
  }
  for (;;) {
    if (g_port[0].echo_left != 0U || g_port[1].echo_left != 0U) {
      echo_pump();
    }
    service(0);
    service(1);
    if (g_stream && g_scan_done) {
      g_scan_done = false;
      print_scan(0);
      print_scan(1);
    }
  }
}

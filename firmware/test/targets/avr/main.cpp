// ATmega2560 test image: runs the portable core's unit tests on the emulated
// chip (simavr, firmware/sim/avr_test_runner). No Arduino core: UART0 is driven
// straight through its registers, polled, at 1 Mbaud.
//
// Protocol with the harness: everything goes out on UART0; the last line is
// "EXIT <n>" (0 = all checks passed, 1 = a check failed or the stack overran),
// after which the chip disables interrupts and sleeps, which makes simavr stop.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#include "check.hpp"

extern "C" {
// From the avr-libc linker script: first byte above .data/.bss/.noinit.
extern uint8_t __heap_start;
}

namespace {

constexpr uint8_t kStackPaint = 0xC5;
// Below this many never-touched bytes between the statics and the deepest
// stack use, the run fails: the stack has (nearly) collided with the statics.
constexpr uint16_t kMinStackHeadroom = 256;

void uart_init() {
  // U2X: baud = F_CPU / (8 * (UBRR + 1)); UBRR = 1 -> 1 Mbaud at 16 MHz.
  UCSR0A = _BV(U2X0);
  UBRR0 = 1;
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = _BV(TXEN0);
}

void uart_flush() {
  loop_until_bit_is_set(UCSR0A, UDRE0);
  // TXC0 is cleared before each byte (out_char), so it marks the end of the last
  // frame. Bounded, in case a simulator does not model TXC.
  for (uint16_t spin = 0; spin < 2000U && bit_is_clear(UCSR0A, TXC0); ++spin) {
  }
}

// Bytes from __heap_start up that still hold the paint: RAM no stack frame (or
// heap) ever reached.
uint16_t untouched_ram() {
  const uint8_t* p = &__heap_start;
  const uint8_t* const end = reinterpret_cast<const uint8_t*>(RAMEND);
  uint16_t n = 0;
  while (p < end && *p == kStackPaint) {
    ++p;
    ++n;
  }
  return n;
}

}  // namespace

// Runs before .data/.bss are set up (avr-libc .init3: SP set, r1 zeroed, no
// stack frames yet) and fills all free RAM with a pattern, so main can report
// the deepest stack use.
extern "C" __attribute__((naked, used, section(".init3"))) void tilde_paint_stack() {
  for (uint8_t* p = &__heap_start; p < reinterpret_cast<uint8_t*>(RAMEND); ++p) {
    *p = kStackPaint;
  }
}

namespace tilde_test {

void out_char(char c) {
  loop_until_bit_is_set(UCSR0A, UDRE0);
  UCSR0A |= _BV(TXC0);  // writing 1 clears it (U2X0 is kept, MPCM0 stays 0)
  UDR0 = static_cast<uint8_t>(c);
}

}  // namespace tilde_test

int main() {
  uart_init();
  tilde_test::out_str("tilde tests on ATmega2560\n");

  const int failures = tilde_test::run_all();

  const uint16_t ram_total = RAMEND + 1U - RAMSTART;
  const uint16_t statics = static_cast<uint16_t>(reinterpret_cast<uintptr_t>(&__heap_start) - RAMSTART);
  const uint16_t untouched = untouched_ram();
  const uint16_t stack_peak = static_cast<uint16_t>(ram_total - statics - untouched);
  tilde_test::out_str("RAM: statics ");
  tilde_test::out_uint(statics);
  tilde_test::out_str(" B, stack peak ");
  tilde_test::out_uint(stack_peak);
  tilde_test::out_str(" B, never touched ");
  tilde_test::out_uint(untouched);
  tilde_test::out_str(" B of ");
  tilde_test::out_uint(ram_total);
  tilde_test::out_str(" B\n");

  bool ok = failures == 0;
  if (untouched < kMinStackHeadroom) {
    tilde_test::out_str("FAIL stack headroom below ");
    tilde_test::out_uint(kMinStackHeadroom);
    tilde_test::out_str(" B: the stack may have overwritten statics\n");
    ok = false;
  }

  tilde_test::out_str(ok ? "EXIT 0\n" : "EXIT 1\n");
  uart_flush();
  cli();
  for (;;) {
    // Sleeping with interrupts off: simavr ends the run (cpu_Done).
    sleep_enable();
    sleep_cpu();
  }
}

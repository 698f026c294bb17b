#include "adc_sampler.hpp"

#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>

namespace tilde {
namespace telehand_mega {
namespace {

constexpr uint8_t kMaxPins = telehand::kSliders;

uint8_t g_pins[kMaxPins];
uint8_t g_count = 0;
uint8_t g_oversample = 1;
uint16_t g_period_us = 500;

// ISR state.
volatile uint8_t g_index = 0;
volatile uint8_t g_rep = 0;
volatile bool g_busy = false;
uint16_t g_acc[kMaxPins];
uint32_t g_start_us = 0;

// Published scans: double buffer, g_ready names the newest complete one.
uint16_t g_done[2][kMaxPins];
uint32_t g_done_us[2];
volatile uint8_t g_ready = 0;
volatile uint32_t g_done_count = 0;
uint32_t g_taken_count = 0;
uint32_t g_skipped = 0;  // finished scans the main loop never took (it fell behind)

// Statistics, updated in the timer ISR.
volatile uint32_t g_overruns = 0;
volatile uint16_t g_jitter_us = 0;
uint32_t g_prev_start_us = 0;

inline void select_pin(uint8_t pin) {
  ADMUX = static_cast<uint8_t>((1U << REFS0) | (pin & 0x07U));  // AVcc reference, right-adjusted
  if ((pin & 0x08U) != 0U) {
    ADCSRB = static_cast<uint8_t>(ADCSRB | (1U << MUX5));
  } else {
    ADCSRB = static_cast<uint8_t>(ADCSRB & ~(1U << MUX5));
  }
}

inline void start_conversion() { ADCSRA = static_cast<uint8_t>(ADCSRA | (1U << ADSC)); }

}  // namespace

void sampler_begin(const uint8_t* pins, uint8_t count, uint16_t scan_hz, uint8_t oversample, uint8_t prescaler_bits) {
  const uint8_t sreg = SREG;
  cli();
  TIMSK1 = 0;
  // Stop the ADC first: a conversion in flight must not land in the new scan.
  ADCSRA = 0;
  ADCSRA = static_cast<uint8_t>(1U << ADIF);  // writing 1 clears a pending ADC interrupt
  for (uint8_t i = 0; i < kMaxPins; ++i) {
    g_acc[i] = 0;
  }
  g_count = count > kMaxPins ? kMaxPins : count;
  for (uint8_t i = 0; i < g_count; ++i) {
    g_pins[i] = static_cast<uint8_t>(pins[i] & 0x0FU);
  }
  g_oversample = oversample == 0U ? 1U : oversample;
  g_period_us = static_cast<uint16_t>(1000000UL / scan_hz);
  g_busy = false;
  g_index = 0;
  g_rep = 0;
  // Digital input buffers off on the analog pins: less noise, less current.
  DIDR0 = 0;
  DIDR2 = 0;
  for (uint8_t i = 0; i < g_count; ++i) {
    if (g_pins[i] < 8U) {
      DIDR0 = static_cast<uint8_t>(DIDR0 | (1U << g_pins[i]));
    } else {
      DIDR2 = static_cast<uint8_t>(DIDR2 | (1U << (g_pins[i] - 8U)));
    }
  }
  ADCSRB = 0;  // no auto trigger: each conversion is started by an ISR
  ADCSRA = static_cast<uint8_t>((1U << ADEN) | (1U << ADIE) | (prescaler_bits & 0x07U));
  // Timer1: CTC on OCR1A, clk/8 = 2 MHz.
  TCCR1A = 0;
  TCCR1B = static_cast<uint8_t>((1U << WGM12) | (1U << CS11));
  OCR1A = static_cast<uint16_t>(2000000UL / scan_hz - 1UL);
  TCNT1 = 0;
  TIFR1 = static_cast<uint8_t>(1U << OCF1A);
  TIMSK1 = static_cast<uint8_t>(1U << OCIE1A);
  g_prev_start_us = 0;
  SREG = sreg;
}

bool sampler_take(telehand::Scan& out) {
  const uint8_t sreg = SREG;
  cli();
  const uint32_t count = g_done_count;
  if (count == g_taken_count) {
    SREG = sreg;
    return false;
  }
  const uint8_t r = g_ready;
  uint16_t sums[kMaxPins];
  for (uint8_t i = 0; i < g_count; ++i) {
    sums[i] = g_done[r][i];
  }
  out.t_us = g_done_us[r];
  g_skipped += count - g_taken_count - 1U;
  g_taken_count = count;
  SREG = sreg;
  const uint8_t os = g_oversample;
  for (uint8_t i = 0; i < g_count; ++i) {
    out.raw[i] = os == 1U ? sums[i] : static_cast<uint16_t>((sums[i] + os / 2U) / os);
  }
  return true;
}

SamplerStats sampler_stats_take() {
  const uint8_t sreg = SREG;
  cli();
  SamplerStats s{g_done_count, g_overruns, g_skipped, g_jitter_us};
  g_jitter_us = 0;
  SREG = sreg;
  return s;
}

}  // namespace telehand_mega
}  // namespace tilde

using namespace tilde::telehand_mega;

ISR(TIMER1_COMPA_vect) {
  const uint32_t now = micros();
  if (g_prev_start_us != 0U) {
    const uint32_t dt = now - g_prev_start_us;
    const uint32_t dev = dt > g_period_us ? dt - g_period_us : g_period_us - dt;
    if (dev > g_jitter_us) {
      g_jitter_us = dev > 0xFFFFUL ? 0xFFFFU : static_cast<uint16_t>(dev);
    }
  }
  g_prev_start_us = now;
  if (g_busy) {
    g_overruns = g_overruns + 1U;
    return;
  }
  g_busy = true;
  g_start_us = now;
  for (uint8_t i = 0; i < g_count; ++i) {
    g_acc[i] = 0;
  }
  g_index = 0;
  g_rep = 0;
  select_pin(g_pins[0]);
  start_conversion();
}

ISR(ADC_vect) {
  const uint16_t v = ADC;  // ADCL then ADCH
  uint8_t i = g_index;
  g_acc[i] = static_cast<uint16_t>(g_acc[i] + v);
  uint8_t rep = static_cast<uint8_t>(g_rep + 1U);
  if (rep < g_oversample) {
    g_rep = rep;
    start_conversion();
    return;
  }
  g_rep = 0;
  ++i;
  if (i < g_count) {
    g_index = i;
    select_pin(g_pins[i]);
    start_conversion();
    return;
  }
  // Scan complete: publish into the buffer the main loop is not reading.
  const uint8_t w = static_cast<uint8_t>(g_ready ^ 1U);
  for (uint8_t k = 0; k < g_count; ++k) {
    g_done[w][k] = g_acc[k];
  }
  g_done_us[w] = g_start_us;
  g_ready = w;
  g_done_count = g_done_count + 1U;
  g_busy = false;
}

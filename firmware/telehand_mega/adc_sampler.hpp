// Timer-paced, interrupt-driven scans of the 12 slider pins.
//
// Timer1 (CTC, 2 MHz tick) fires once per scan period; its ISR starts the first
// conversion, and each ADC-complete ISR stores the result, moves the mux and starts
// the next, so every conversion samples the pin the mux was set to at its start.
// ADC clock: ADC_CLOCK_KHZ, 1 MHz by default (prescaler 16, 13 us a conversion,
// 170 us a scan): the datasheet's full 10 bits need 200 kHz or less; at 1 MHz it is
// about 9 effective bits, and the low-pass averages that noise. The short scan is
// what keeps the twin latency under 2 ms; see docs/telehand.md.
#pragma once

#include <stdint.h>

#include "telehand/telehand_app.hpp"

namespace tilde {
namespace telehand_mega {

struct SamplerStats {
  uint32_t scans;
  uint32_t overruns;   // periods that began while the previous scan still ran
  uint32_t skipped;    // scans finished but never processed (the main loop fell behind)
  uint16_t jitter_us;  // worst |start-to-start - period| since the last take
};

// (Re)starts sampling; safe to call while running.
void sampler_begin(const uint8_t* pins, uint8_t count, uint16_t scan_hz, uint8_t oversample, uint8_t prescaler_bits);
// Copies the newest finished scan, if one is newer than the last taken. Averages the
// oversampled sums. Call from the main loop.
bool sampler_take(telehand::Scan& out);
SamplerStats sampler_stats_take();

}  // namespace telehand_mega
}  // namespace tilde

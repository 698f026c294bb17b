// Everything the TeleHand can be told: calibration, filter, rates, twin mode.
// Parameters are read and written by id through the protocol; their ids, limits and
// defaults come from protocol/tilde.yaml (messages.gen.hpp), so nothing is defined twice.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/messages.gen.hpp"
#include "storage/storage.hpp"

namespace tilde {
namespace telehand {

constexpr size_t kSliders = proto::kJoints;
constexpr int32_t kStrokeUm = 20000;
// A conversion is 13 ADC clocks (ADC_CLOCK_KHZ).
constexpr uint32_t kConversionClocks = 13;
// The sampler may use at most this share of each scan period, in permille.
constexpr uint32_t kMaxAdcLoadPermille = 800;

struct Config {
  uint16_t raw_min[kSliders];
  uint16_t raw_max[kSliders];
  uint8_t invert[kSliders];
  uint8_t joint_map[kSliders];  // joint driven by slider i
  uint8_t pin[kSliders];        // analog pin of slider i
  uint16_t filter_cutoff_hz;
  uint8_t deadband_counts;
  uint16_t scan_hz;
  uint8_t oversample;
  uint16_t adc_clock_khz;  // 125, 250, 500 or 1000
  uint16_t sliders_hz;
  uint16_t sliders_twin_hz;  // the host stream's rate while twin forwarding is on
  uint16_t twin_hz;
  uint8_t twin_enable;
  uint32_t host_baud;  // applied by the board at boot
};

// The schema's defaults.
void config_defaults(Config& c);

// Reads a parameter. Returns Error::NONE, or why not.
proto::Error config_get(const Config& c, uint16_t param, uint8_t index, int32_t& value);
// Validates and writes a parameter (limits from the schema, plus cross-checks such as
// the ADC time budget). On error `c` is unchanged and `detail` names the limit.
proto::Error config_set(Config& c, uint16_t param, uint8_t index, int32_t value, uint16_t& detail);

// ADC prescaler bits (ADPS2:0) for a clock, or 0 if the clock is not one of the four.
uint8_t adc_prescaler_bits(uint16_t clock_khz);

// True when the joint map is a permutation of 0..11.
bool joint_map_valid(const Config& c);

// Persistence: one versioned, CRC-checked record.
constexpr uint16_t kConfigAddr = 0x0000;
constexpr uint16_t kConfigMagic = 0x4C54;  // "TL"
constexpr uint8_t kConfigVersion = 4;
constexpr size_t kConfigPayload = 4U * kSliders + 3U * kSliders + 2U + 1U + 2U + 1U + 2U + 2U + 2U + 1U + 4U + 2U;

bool config_save(Storage& s, const Config& c);
// Loads the stored config; on a missing or corrupt record leaves `c` as it was and
// returns false.
bool config_load(Storage& s, Config& c);

// Board id: 16 random bytes made once and kept in their own record.
constexpr uint16_t kUidAddr = 0x0100;
constexpr uint16_t kUidMagic = 0x4955;  // "UI"

}  // namespace telehand
}  // namespace tilde

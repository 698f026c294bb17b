// Everything the DeltaHand can be told: gains, limits, rates, safety times, the
// potentiometer calibration. Ids, limits and defaults come from protocol/tilde.yaml
// (messages.gen.hpp), so nothing is defined twice.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/messages.gen.hpp"
#include "storage/storage.hpp"

namespace tilde {
namespace deltahand {

constexpr uint8_t kJoints = static_cast<uint8_t>(proto::kJoints);
constexpr int32_t kStrokeUm = 20000;
// A reading more than this beyond either end of the stroke is an ADC fault (an open
// wiper or a broken wire reads at a rail).
constexpr int32_t kPositionMarginUm = 1500;

// Who the board is, for INFO.
struct BoardInfo {
  proto::BoardKind kind;
  uint8_t uid[16];
  bool persistent;  // CONFIG_STORE SAVE survives a reset
  bool is_virtual;
};

struct Config {
  int32_t kp[kJoints];
  int32_t ki[kJoints];
  int32_t kd[kJoints];
  uint16_t kff[kJoints];
  uint16_t deadband_um[kJoints];
  uint16_t max_effort[kJoints];
  int16_t target_min_um[kJoints];
  int16_t target_max_um[kJoints];
  uint16_t pos_scale[kJoints];  // um per 1000 counts
  int16_t pos_offset_um[kJoints];
  int32_t slew_um_per_s;
  uint16_t watchdog_ms;
  uint8_t watchdog_action;  // 0 hold, 1 stop
  uint16_t stall_ms;
  uint16_t stall_effort;
  uint16_t stall_motion_um;
  uint16_t state_hz;
  uint16_t control_hz;
  uint16_t i2c_khz;
  uint8_t twin_enable;
};

void config_defaults(Config& c);
// Reads a parameter. Returns Error::NONE, or why not.
proto::Error config_get(const Config& c, uint16_t param, uint8_t index, int32_t& value);
// Validates and writes one parameter: the schema's limits plus cross-checks (target
// limits ordered, STATE_HZ <= CONTROL_HZ, the bus cycle fits CONTROL_HZ). On error `c`
// is unchanged and `detail` names the limit involved.
proto::Error config_set(Config& c, uint16_t param, uint8_t index, int32_t value, uint16_t& detail);

// Bus time of one control cycle at i2c_khz (12 ADC reads, every motor's PWM
// registers, the motor boards' health check), from the bus-time model, in us.
uint32_t cycle_bus_us(uint16_t i2c_khz);

// Persistence: one versioned, CRC-checked record.
constexpr uint16_t kConfigAddr = 0x0000;
constexpr uint16_t kConfigMagic = 0x4844;  // "DH"
constexpr uint8_t kConfigVersion = 1;

bool config_save(Storage& s, const Config& c);
// Loads the stored config; on a missing or corrupt record leaves `c` as it was and
// returns false.
bool config_load(Storage& s, Config& c);

}  // namespace deltahand
}  // namespace tilde

#include "deltahand/deltahand_config.hpp"

#include "drivers/bus_time.hpp"
#include "drivers/motor_bank.hpp"
#include "protocol/param_check.hpp"
#include "protocol/wire.hpp"
#include "storage/record.hpp"

namespace tilde {
namespace deltahand {

using proto::Error;
namespace param = proto::param;

namespace {

int32_t def(uint16_t id, uint8_t i = 0) { return proto::param_default(id, i); }

// CPU time the board spends per control step (PID + safety, the JOINT_STATE frame,
// the serial work between transactions), kept free in every period: about 10,000
// Cortex-M0 cycles at 48 MHz.
constexpr uint32_t kCpuBudgetUs = 200;

}  // namespace

void config_defaults(Config& c) {
  for (uint8_t i = 0; i < kJoints; ++i) {
    c.kp[i] = def(param::kKp, i);
    c.ki[i] = def(param::kKi, i);
    c.kd[i] = def(param::kKd, i);
    c.kff[i] = static_cast<uint16_t>(def(param::kKff, i));
    c.deadband_um[i] = static_cast<uint16_t>(def(param::kDeadbandUm, i));
    c.max_effort[i] = static_cast<uint16_t>(def(param::kMaxEffort, i));
    c.target_min_um[i] = static_cast<int16_t>(def(param::kTargetMinUm, i));
    c.target_max_um[i] = static_cast<int16_t>(def(param::kTargetMaxUm, i));
    c.pos_scale[i] = static_cast<uint16_t>(def(param::kPosScale, i));
    c.pos_offset_um[i] = static_cast<int16_t>(def(param::kPosOffsetUm, i));
  }
  c.slew_um_per_s = def(param::kSlewUmPerS);
  c.watchdog_ms = static_cast<uint16_t>(def(param::kWatchdogMs));
  c.watchdog_action = static_cast<uint8_t>(def(param::kWatchdogAction));
  c.stall_ms = static_cast<uint16_t>(def(param::kStallMs));
  c.stall_effort = static_cast<uint16_t>(def(param::kStallEffort));
  c.stall_motion_um = static_cast<uint16_t>(def(param::kStallMotionUm));
  c.state_hz = static_cast<uint16_t>(def(param::kStateHz));
  c.control_hz = static_cast<uint16_t>(def(param::kControlHz));
  c.i2c_khz = static_cast<uint16_t>(def(param::kI2cKhz));
  c.twin_enable = static_cast<uint8_t>(def(param::kTwinEnable));
}

uint32_t cycle_bus_us(uint16_t i2c_khz) {
  drivers::BusTiming t;
  t.clock_hz = static_cast<uint32_t>(i2c_khz) * 1000U;
  // Per joint: the ADC read (pointer, repeated START, 2 bytes), the next conversion's
  // start (pointer + config word), and the motor's PWM OFF registers (pointer + 2).
  const uint32_t per_joint_ns = drivers::write_read_ns(t, 1, 2) + drivers::write_ns(t, 3) + drivers::write_ns(t, 3);
  // Plus the motor boards' health check, a MODE1 read every kCheckSteps cycles, as the
  // share of it each cycle carries (the loop absorbs the odd long cycle without losing one).
  const uint32_t check_ns = drivers::write_read_ns(t, 1, 1) / drivers::MotorBank::kCheckSteps;
  return (per_joint_ns * kJoints + check_ns + 999U) / 1000U;
}

namespace {

bool fits(uint16_t control_hz, uint16_t i2c_khz) {
  return (cycle_bus_us(i2c_khz) + kCpuBudgetUs) * control_hz <= 1000000U;
}

}  // namespace

Error config_get(const Config& c, uint16_t id, uint8_t index, int32_t& value) {
  const Error e = proto::param_check_read(id, index, proto::kBoardDeltaHand);
  if (e != Error::NONE) {
    return e;
  }
  switch (id) {
    case param::kKp: value = c.kp[index]; break;
    case param::kKi: value = c.ki[index]; break;
    case param::kKd: value = c.kd[index]; break;
    case param::kKff: value = c.kff[index]; break;
    case param::kDeadbandUm: value = c.deadband_um[index]; break;
    case param::kMaxEffort: value = c.max_effort[index]; break;
    case param::kTargetMinUm: value = c.target_min_um[index]; break;
    case param::kTargetMaxUm: value = c.target_max_um[index]; break;
    case param::kPosScale: value = c.pos_scale[index]; break;
    case param::kPosOffsetUm: value = c.pos_offset_um[index]; break;
    case param::kSlewUmPerS: value = c.slew_um_per_s; break;
    case param::kWatchdogMs: value = c.watchdog_ms; break;
    case param::kWatchdogAction: value = c.watchdog_action; break;
    case param::kStallMs: value = c.stall_ms; break;
    case param::kStallEffort: value = c.stall_effort; break;
    case param::kStallMotionUm: value = c.stall_motion_um; break;
    case param::kStateHz: value = c.state_hz; break;
    case param::kControlHz: value = c.control_hz; break;
    case param::kI2cKhz: value = c.i2c_khz; break;
    case param::kTwinEnable: value = c.twin_enable; break;
    default: return Error::UNKNOWN_PARAM;
  }
  return Error::NONE;
}

Error config_set(Config& c, uint16_t id, uint8_t index, int32_t value, uint16_t& detail) {
  const Error e = proto::param_check_write(id, index, value, proto::kBoardDeltaHand, detail);
  if (e != Error::NONE) {
    return e;
  }
  const uint16_t v16 = static_cast<uint16_t>(value);
  const int16_t s16 = static_cast<int16_t>(value);
  switch (id) {
    case param::kKp: c.kp[index] = value; break;
    case param::kKi: c.ki[index] = value; break;
    case param::kKd: c.kd[index] = value; break;
    case param::kKff: c.kff[index] = v16; break;
    case param::kDeadbandUm: c.deadband_um[index] = v16; break;
    case param::kMaxEffort: c.max_effort[index] = v16; break;
    case param::kTargetMinUm:
      if (s16 >= c.target_max_um[index]) {
        detail = param::kTargetMaxUm;
        return Error::OUT_OF_RANGE;
      }
      c.target_min_um[index] = s16;
      break;
    case param::kTargetMaxUm:
      if (s16 <= c.target_min_um[index]) {
        detail = param::kTargetMinUm;
        return Error::OUT_OF_RANGE;
      }
      c.target_max_um[index] = s16;
      break;
    case param::kPosScale: c.pos_scale[index] = v16; break;
    case param::kPosOffsetUm: c.pos_offset_um[index] = s16; break;
    case param::kSlewUmPerS: c.slew_um_per_s = value; break;
    case param::kWatchdogMs: c.watchdog_ms = v16; break;
    case param::kWatchdogAction: c.watchdog_action = static_cast<uint8_t>(value); break;
    case param::kStallMs: c.stall_ms = v16; break;
    case param::kStallEffort: c.stall_effort = v16; break;
    case param::kStallMotionUm: c.stall_motion_um = v16; break;
    case param::kStateHz:
      if (v16 > c.control_hz) {
        detail = param::kControlHz;
        return Error::OUT_OF_RANGE;
      }
      c.state_hz = v16;
      break;
    case param::kControlHz:
      if (!fits(v16, c.i2c_khz)) {
        detail = param::kI2cKhz;
        return Error::OUT_OF_RANGE;
      }
      if (v16 < c.state_hz) {
        detail = param::kStateHz;
        return Error::OUT_OF_RANGE;
      }
      c.control_hz = v16;
      break;
    case param::kI2cKhz:
      if (!fits(c.control_hz, v16)) {
        detail = param::kControlHz;
        return Error::OUT_OF_RANGE;
      }
      c.i2c_khz = v16;
      break;
    case param::kTwinEnable: c.twin_enable = static_cast<uint8_t>(value); break;
    default: return Error::UNKNOWN_PARAM;
  }
  return Error::NONE;
}

// ---- persistence ------------------------------------------------------------------
// Two records (a record holds at most 255 bytes): the gains as i32, then everything
// else as i16 (SLEW as i32). Loading goes through config_set, so a stored value this
// build would reject makes the whole load fail and the defaults stay.
namespace {

constexpr uint16_t kGainIds[] = {param::kKp, param::kKi, param::kKd};
constexpr uint16_t kJointIds[] = {param::kKff, param::kTargetMinUm, param::kTargetMaxUm, param::kDeadbandUm,
                                  param::kMaxEffort, param::kPosScale, param::kPosOffsetUm};
// Order matters on load: I2C before CONTROL before STATE (each checks the others).
constexpr uint16_t kScalarIds[] = {param::kWatchdogMs, param::kWatchdogAction, param::kStallMs,
                                   param::kStallEffort, param::kStallMotionUm, param::kI2cKhz,
                                   param::kControlHz,  param::kStateHz,        param::kTwinEnable};
constexpr size_t kGainsLen = sizeof kGainIds / sizeof kGainIds[0] * kJoints * 4U;
constexpr size_t kRestLen =
    sizeof kJointIds / sizeof kJointIds[0] * kJoints * 2U + 4U + sizeof kScalarIds / sizeof kScalarIds[0] * 2U;
constexpr uint16_t kRestAddr = 0x0100;
static_assert(kGainsLen <= 255U && kRestLen <= 255U, "a record holds at most 255 bytes");

int32_t get(const Config& c, uint16_t id, uint8_t i) {
  int32_t v = 0;
  (void)config_get(c, id, i, v);
  return v;
}

}  // namespace

bool config_save(Storage& s, const Config& c) {
  uint8_t gains[kGainsLen];
  uint8_t* p = gains;
  for (uint16_t id : kGainIds) {
    for (uint8_t i = 0; i < kJoints; ++i) {
      p = proto::put_i32(p, get(c, id, i));
    }
  }
  uint8_t rest[kRestLen];
  p = rest;
  for (uint16_t id : kJointIds) {
    for (uint8_t i = 0; i < kJoints; ++i) {
      p = proto::put_i16(p, static_cast<int16_t>(get(c, id, i)));
    }
  }
  p = proto::put_i32(p, c.slew_um_per_s);
  for (uint16_t id : kScalarIds) {
    p = proto::put_i16(p, static_cast<int16_t>(get(c, id, 0)));
  }
  if (!record_store(s, kConfigAddr, kConfigMagic, kConfigVersion, gains, sizeof gains) ||
      !record_store(s, kRestAddr, kConfigMagic, kConfigVersion, rest, sizeof rest)) {
    return false;
  }
  Config back = c;
  return config_load(s, back);
}

bool config_load(Storage& s, Config& out) {
  uint8_t gains[kGainsLen];
  uint8_t rest[kRestLen];
  if (record_load(s, kConfigAddr, kConfigMagic, kConfigVersion, gains, sizeof gains) != RecordStatus::OK ||
      record_load(s, kRestAddr, kConfigMagic, kConfigVersion, rest, sizeof rest) != RecordStatus::OK) {
    return false;
  }
  Config c;
  config_defaults(c);
  // Relax the cross-checked fields so stored values apply in any order.
  c.state_hz = 0;
  c.control_hz = 20;
  for (uint8_t i = 0; i < kJoints; ++i) {
    c.target_min_um[i] = 0;
    c.target_max_um[i] = static_cast<int16_t>(kStrokeUm);
  }
  uint16_t detail = 0;
  const uint8_t* p = gains;
  for (uint16_t id : kGainIds) {
    for (uint8_t i = 0; i < kJoints; ++i, p += 4) {
      if (config_set(c, id, i, proto::get_i32(p), detail) != Error::NONE) {
        return false;
      }
    }
  }
  p = rest;
  for (uint16_t id : kJointIds) {
    for (uint8_t i = 0; i < kJoints; ++i, p += 2) {
      if (config_set(c, id, i, proto::get_i16(p), detail) != Error::NONE) {
        return false;
      }
    }
  }
  if (config_set(c, param::kSlewUmPerS, 0, proto::get_i32(p), detail) != Error::NONE) {
    return false;
  }
  p += 4;
  for (uint16_t id : kScalarIds) {
    if (config_set(c, id, 0, proto::get_i16(p), detail) != Error::NONE) {
      return false;
    }
    p += 2;
  }
  out = c;
  return true;
}

}  // namespace deltahand
}  // namespace tilde

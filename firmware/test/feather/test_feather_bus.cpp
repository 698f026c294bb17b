// The Feather's I2C bus through the SAMD core's Wire when a chip misbehaves: every
// endTransmission() error code, requestFrom() short, calls stalled by a chip holding
// SCL. The board must raise the fault, keep every motor within its limits and run on.
#include <Arduino.h>
#include <Wire.h>

#include "check.hpp"
#include "deltahand_feather/board_map.hpp"
#include "feather/rig.hpp"

using feather_test::Decoded;
using feather_test::Frame;
using feather_test::Rig;
using tilde::proto::FaultCode;
using tilde::proto::JointState;
using tilde::proto::Mode;

namespace {

constexpr uint8_t kChip = 1;  // the ADS1015 at 0x49: joints 2, 3, 8, 9
constexpr uint16_t kChipJoints = (1U << 2) | (1U << 3) | (1U << 8) | (1U << 9);
constexpr uint8_t kBoard = 1;  // the motor wing at 0x61: joints 4..7
constexpr uint16_t kBoardJoints = 0x00F0;

uint16_t bit(FaultCode c) { return static_cast<uint16_t>(1U << static_cast<unsigned>(c)); }

// Runs ms with the host sending SET_TARGETS every 20 ms (the watchdog's 200 ms apart).
void run_commanding(Rig& rig, double ms, int16_t um) {
  const uint64_t end = rig.now_ns() + static_cast<uint64_t>(ms * 1e6);
  while (rig.now_ns() < end) {
    rig.set_targets_um(um);
    rig.run_for_ms(20);
  }
}

// Joints reported with FAULT `code`, as a bit per joint.
uint16_t faulted(const Decoded& d, FaultCode code) {
  uint16_t joints = 0;
  tilde::proto::Fault f;
  for (const Frame& fr : d.frames) {
    if (feather_test::unpack(fr, f) && f.fault == static_cast<uint8_t>(code) && f.joint < 16U) {
      joints = static_cast<uint16_t>(joints | (1U << f.joint));
    }
  }
  return joints;
}

bool last_state(const Decoded& d, JointState& js) {
  for (auto it = d.frames.rbegin(); it != d.frames.rend(); ++it) {
    if (feather_test::unpack(*it, js)) {
      return true;
    }
  }
  return false;
}

// Boots, moves every joint to 12 mm in POSITION mode, breaks chip `addr` with `fault`
// for 300 ms, then checks that `code` was raised for `joints` alone, that those
// joints' motors coast (when `coast`), and that the rest kept tracking.
void chip_fault(uint8_t addr, const TwoWire::Fault& fault, FaultCode code, uint16_t joints, bool coast) {
  Rig rig;
  rig.boot();
  rig.run_for_ms(100);
  rig.set_mode(Mode::POSITION);
  run_commanding(rig, 1000, 12000);
  JointState js{};
  REQUIRE(last_state(rig.host(), js));
  REQUIRE_EQ(js.fault_flags, 0U);

  Wire.set_fault(addr, fault);
  run_commanding(rig, 300, 12000);
  const uint64_t failed = Wire.failed();
  run_commanding(rig, 200, 14000);  // the healthy joints keep following the host
  Wire.clear_faults();
  run_commanding(rig, 300, 14000);

  const Decoded d = rig.host();
  CHECK_EQ(d.counters.errors(), 0U);
  CHECK_GT(failed, 0U);
  CHECK_EQ(faulted(d, code), joints);
  REQUIRE(last_state(d, js));
  CHECK_NE(js.fault_flags & bit(code), 0U);
  CHECK_EQ(js.mode, static_cast<uint8_t>(Mode::POSITION));
  CHECK_EQ(rig.limit_violations(), 0U);
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    if ((joints & (1U << j)) != 0U) {
      if (coast) {
        CHECK_EQ(rig.drive(j), 0.0);
      }
    } else {
      CHECK(rig.plant(j).position_mm() > 13.5);  // kept tracking, 12 -> 14 mm
      CHECK(rig.plant(j).position_mm() < 14.5);
    }
  }
  // Cleared, the joints come back: no new fault, the LED goes out.
  rig.fault_clear(bit(code));
  run_commanding(rig, 300, 14000);
  REQUIRE(last_state(rig.host(), js));
  CHECK_EQ(js.fault_flags, 0U);
  CHECK_EQ(fake::pin_level(tilde::board::kPinLed), LOW);
}

TwoWire::Fault end_code(int code, uint64_t hold_ns = 0) {
  TwoWire::Fault f;
  f.end_code = code;
  f.hold_ns = hold_ns;
  return f;
}

}  // namespace

TEST_CASE("feather bus: an ADC NACKing its address (endTransmission 2) is ADC_TIMEOUT") {
  chip_fault(tilde::board::kAdcAddr[kChip], end_code(2), FaultCode::ADC_TIMEOUT, kChipJoints, true);
}

TEST_CASE("feather bus: an ADC NACKing data (endTransmission 3) is ADC_TIMEOUT") {
  chip_fault(tilde::board::kAdcAddr[kChip], end_code(3), FaultCode::ADC_TIMEOUT, kChipJoints, true);
}

TEST_CASE("feather bus: endTransmission 4 (the AVR core's other error) is ADC_TIMEOUT") {
  chip_fault(tilde::board::kAdcAddr[kChip], end_code(4), FaultCode::ADC_TIMEOUT, kChipJoints, true);
}

TEST_CASE("feather bus: endTransmission 5 after a 25 ms timeout is ADC_TIMEOUT") {
  // What the AVR core returns after its timeout; the SAMD core 1.7.16 has none.
  chip_fault(tilde::board::kAdcAddr[kChip], end_code(5, 25000000ULL), FaultCode::ADC_TIMEOUT, kChipJoints, true);
}

TEST_CASE("feather bus: requestFrom short of bytes is ADC_TIMEOUT and never a reading") {
  TwoWire::Fault f;
  f.request_count = 1;  // one byte of the two-byte conversion register
  chip_fault(tilde::board::kAdcAddr[kChip], f, FaultCode::ADC_TIMEOUT, kChipJoints, true);
}

TEST_CASE("feather bus: a motor wing that NACKs is MOTOR_BOARD_LOST with every motor off until it comes back") {
  Rig rig;
  rig.boot();
  rig.run_for_ms(100);
  rig.set_mode(Mode::POSITION);
  run_commanding(rig, 1000, 12000);
  Wire.set_fault(tilde::board::kMotorAddr[kBoard], end_code(2));
  run_commanding(rig, 300, 14000);
  // While the wing is down, every motor the firmware can still reach is off (each finger has an
  // actuator on every wing). The NACKing wing's own outputs keep what they last got: unreachable.
  bool any_driven = false;
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    const bool on_lost_wing = (kBoardJoints & (1U << j)) != 0U;
    any_driven = any_driven || (!on_lost_wing && rig.drive(j) != 0.0);
  }
  CHECK_FALSE(any_driven);
  Wire.clear_faults();  // the wing answers again: it is set up and the hand moves on to 14 mm
  run_commanding(rig, 800, 14000);

  const Decoded d = rig.host();
  CHECK_EQ(d.counters.errors(), 0U);
  CHECK_EQ(rig.limit_violations(), 0U);
  int raised = 0;
  tilde::proto::Fault f;
  for (const Frame& fr : d.frames) {
    if (feather_test::unpack(fr, f) && f.fault == static_cast<uint8_t>(FaultCode::MOTOR_BOARD_LOST)) {
      ++raised;
      CHECK_EQ(f.detail & 0xFF, tilde::board::kMotorAddr[kBoard]);  // it names the wing
    }
  }
  CHECK_EQ(raised, 1);
  JointState js{};
  REQUIRE(last_state(d, js));
  CHECK_NE(js.fault_flags & bit(FaultCode::MOTOR_BOARD_LOST), 0U);  // latched until cleared
  CHECK_EQ(js.mode, static_cast<uint8_t>(Mode::POSITION));
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    CHECK(rig.plant(j).position_mm() > 13.5);
    CHECK(rig.plant(j).position_mm() < 14.5);
  }
  rig.fault_clear(bit(FaultCode::MOTOR_BOARD_LOST));
  run_commanding(rig, 100, 14000);
  REQUIRE(last_state(rig.host(), js));
  CHECK_EQ(js.fault_flags, 0U);
}

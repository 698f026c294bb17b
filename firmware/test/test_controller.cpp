#include "check.hpp"
#include "control/controller.hpp"
#include "test_util.hpp"

using tilde::control::Controller;
using tilde::control::ControllerConfig;
using tilde::control::FaultEvent;
using tilde::control::kJoints;
using tilde::control::MotorCommand;
using tilde::control::MotorOutput;
using tilde::proto::Error;
using tilde::proto::FaultCode;
using tilde::proto::Mode;
using tilde::proto::Port;

namespace {

// Records what the supervisor hands the driver.
class FakeMotors : public MotorOutput {
 public:
  void write(const MotorCommand& c) override {
    last = c;
    ++writes;
  }
  bool flush_step() override { return false; }
  bool flush_pending() const override { return false; }
  MotorCommand last{};
  uint32_t writes = 0;
};

constexpr uint16_t kHz = 250;
constexpr uint32_t kPeriod = 4000;

ControllerConfig config(int32_t kp = 400, uint16_t max_effort = 1000) {
  ControllerConfig c{};
  for (uint8_t i = 0; i < kJoints; ++i) {
    c.gains[i] = tilde::control::PidGains{kp, 0, 0, 0, max_effort};
    c.kff[i] = 0;
    c.min_um[i] = 1000;
    c.max_um[i] = 19000;
  }
  c.slew_um_per_s = 50000;  // 200 um per step at 250 Hz
  c.rate_hz = kHz;
  c.watchdog_ms = 200;
  c.watchdog_stop = false;
  c.stall_ms = 100;  // 25 steps
  c.stall_effort = 900;
  c.stall_motion_um = 200;
  return c;
}

struct Rig {
  Controller ctl;
  FakeMotors motors;
  int16_t pos[kJoints];
  uint32_t now = 0;
  explicit Rig(const ControllerConfig& c = config()) {
    ctl.configure(c);
    for (uint8_t i = 0; i < kJoints; ++i) {
      pos[i] = 5000;
    }
  }
  void step(uint16_t valid = 0x0FFF) {
    now += kPeriod;
    ctl.step(pos, valid, now, motors);
  }
  void targets(int16_t v, Port src = Port::HOST) {
    int16_t t[kJoints];
    for (int16_t& x : t) {
      x = v;
    }
    ctl.set_targets(src, t, now);
  }
  bool has_fault(FaultCode c) const { return (ctl.fault_flags() & (1U << static_cast<unsigned>(c))) != 0U; }
};

bool all_zero(const MotorCommand& c) {
  for (int16_t e : c.effort) {
    if (e != 0) {
      return false;
    }
  }
  return true;
}

}  // namespace

TEST_CASE("controller: IDLE coasts every motor, and POSITION needs a reading first") {
  Rig r;
  CHECK(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::BUSY);
  r.step();
  CHECK_EQ(r.motors.writes, 1U);
  CHECK(all_zero(r.motors.last));
  CHECK(r.motors.last.mode == Mode::IDLE);
  r.targets(9000);  // ignored in IDLE
  r.step();
  CHECK(all_zero(r.motors.last));
}

TEST_CASE("controller: entering POSITION starts at the measured positions, clamped to the limits") {
  Rig r;
  r.pos[0] = 500;    // below TARGET_MIN
  r.pos[1] = 19500;  // above TARGET_MAX
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.step();
  CHECK_EQ(r.motors.last.target_um[0], 1000);
  CHECK_EQ(r.motors.last.target_um[1], 19000);
  CHECK_EQ(r.motors.last.target_um[2], 5000);
  CHECK_EQ(r.motors.last.effort[2], 0);      // no jump where it already is
  CHECK_EQ(r.motors.last.effort[0], 200);    // 0.5 mm x 400 permille/mm, toward the limit
  CHECK_EQ(r.motors.last.effort[1], -200);
}

TEST_CASE("controller: targets are clamped to the limits and slewed") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(30000);
  for (int k = 1; k <= 10; ++k) {
    r.step();
    CHECK_EQ(r.motors.last.target_um[3], 5000 + 200 * k);
  }
  for (int k = 0; k < 100; ++k) {
    r.targets(30000);  // keeps the watchdog fed
    for (uint8_t i = 0; i < kJoints; ++i) {
      r.pos[i] = r.motors.last.target_um[i];  // and the joints follow: no stall
    }
    r.step();
  }
  CHECK_EQ(r.motors.last.target_um[3], 19000);
  r.targets(-5);
  r.step();
  CHECK_EQ(r.motors.last.target_um[3], 18800);
}

TEST_CASE("controller: each mode takes targets from its own source only") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  CHECK_FALSE(r.ctl.set_targets(Port::TWIN, {6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000}, r.now));
  REQUIRE(r.ctl.set_mode(Mode::TWIN, r.now, r.motors) == Error::NONE);
  CHECK_FALSE(r.ctl.set_targets(Port::HOST, {6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000}, r.now));
  CHECK(r.ctl.set_targets(Port::TWIN, {6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000, 6000}, r.now));
  r.step();
  CHECK_EQ(r.motors.last.target_um[0], 5200);
  // Taking over keeps the commanded target: no jump back to the last host request.
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.step();
  CHECK_EQ(r.motors.last.target_um[0], 5200);
}

TEST_CASE("controller: estop cuts at once and latches until cleared") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(15000);
  r.pos[0] = 3000;
  r.step();
  CHECK_NE(r.motors.last.effort[0], 0);
  const uint32_t before = r.motors.writes;
  CHECK(r.ctl.set_mode(Mode::ESTOP, r.now, r.motors) == Error::NONE);
  CHECK_EQ(r.motors.writes, before + 1U);  // written now, not at the next step
  CHECK(all_zero(r.motors.last));
  CHECK(r.motors.last.mode == Mode::ESTOP);
  CHECK(r.has_fault(FaultCode::ESTOP));
  r.targets(9000);
  r.step();
  CHECK(all_zero(r.motors.last));
  CHECK(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::BAD_MODE);
  CHECK(r.ctl.set_mode(Mode::IDLE, r.now, r.motors) == Error::FAULT_ACTIVE);
  r.ctl.clear_faults(1U << static_cast<unsigned>(FaultCode::ESTOP));
  CHECK(r.ctl.set_mode(Mode::IDLE, r.now, r.motors) == Error::NONE);
  CHECK(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
}

TEST_CASE("controller: the watchdog holds (or stops) and reports once") {
  for (int stop = 0; stop <= 1; ++stop) {
    ControllerConfig c = config();
    c.watchdog_stop = stop != 0;
    Rig r(c);
    r.step();
    REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
    r.targets(5500);  // a small error: no saturation, so no stall either
    for (int k = 0; k < 50; ++k) {  // 200 ms: not yet
      r.step();
    }
    CHECK_FALSE(r.has_fault(FaultCode::WATCHDOG));
    const int16_t t_before = r.motors.last.target_um[0];
    r.step();
    CHECK(r.has_fault(FaultCode::WATCHDOG));
    FaultEvent e{};
    REQUIRE(r.ctl.pop_fault(e));
    CHECK(e.code == FaultCode::WATCHDOG);
    CHECK_FALSE(r.ctl.pop_fault(e));
    for (int k = 0; k < 20; ++k) {
      r.step();
    }
    CHECK_FALSE(r.ctl.pop_fault(e));  // reported once
    if (stop != 0) {
      CHECK(all_zero(r.motors.last));
    } else {
      CHECK_LE(r.motors.last.target_um[0], t_before + 200);  // held where it was
      CHECK_GT(r.motors.last.effort[0], 0);                    // still under control
    }
    r.targets(5600);  // a valid target resumes
    r.step();
    CHECK_FALSE(all_zero(r.motors.last));
  }
}

TEST_CASE("controller: in TWIN the watchdog reports a lost twin link") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::TWIN, r.now, r.motors) == Error::NONE);
  for (int k = 0; k < 51; ++k) {
    r.step();
  }
  CHECK(r.has_fault(FaultCode::TWIN_LINK_LOST));
  CHECK_FALSE(r.has_fault(FaultCode::WATCHDOG));
}

TEST_CASE("controller: motors not ready (a motor board down): all off, no stall, resume from the measured positions") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(12000);
  for (int k = 0; k < 10; ++k) {
    r.step();
  }
  REQUIRE_EQ(r.motors.last.target_um[0], 7000);
  REQUIRE(r.motors.last.effort[0] > 0);
  // Down for 40 steps (longer than the 25-step stall time) while the host goes on
  // asking for 12 mm and the joints sag to 4 mm: nothing driven, no stall.
  r.ctl.set_motors_ready(false);
  for (int k = 0; k < 40; ++k) {
    r.targets(12000);
    for (uint8_t i = 0; i < kJoints; ++i) {
      r.pos[i] = static_cast<int16_t>(5000 - 25 * k);
    }
    r.step();
    REQUIRE(all_zero(r.motors.last));
    CHECK(r.motors.last.mode == Mode::POSITION);
  }
  CHECK(r.ctl.mode() == Mode::POSITION);
  CHECK_FALSE(r.has_fault(FaultCode::STALL));
  CHECK_EQ(r.ctl.disabled(), 0);
  // Ready: the targets start where the joints are, no effort jump.
  r.ctl.set_motors_ready(true);
  r.step();
  const int16_t p = r.pos[0];
  for (uint8_t i = 0; i < kJoints; ++i) {
    CHECK_EQ(r.motors.last.target_um[i], p);
    CHECK_EQ(r.motors.last.effort[i], 0);
  }
  // The next target moves on from there, slewed.
  r.targets(12000);
  r.step();
  CHECK_EQ(r.motors.last.target_um[0], p + 200);
  CHECK_EQ(r.motors.last.effort[0], 80);  // 0.2 mm x 400 permille/mm
  // Not ready in IDLE: nothing to resume; entering POSITION starts from the joints.
  r.ctl.set_motors_ready(false);
  REQUIRE(r.ctl.set_mode(Mode::IDLE, r.now, r.motors) == Error::NONE);
  r.step();
  r.ctl.set_motors_ready(true);
  r.pos[0] = 8000;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.step();
  CHECK_EQ(r.motors.last.target_um[0], 8000);
  CHECK_EQ(r.motors.last.effort[0], 0);
}

TEST_CASE("controller: a stalled joint is switched off and named") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(15000);
  FaultEvent e{};
  int k = 0;
  for (; k < 200 && !r.has_fault(FaultCode::STALL); ++k) {
    for (uint8_t i = 0; i < kJoints; ++i) {
      if (i != 4) {  // the others follow their targets
        r.pos[i] = r.motors.last.target_um[i];
      }
    }
    r.step();
  }
  REQUIRE(r.has_fault(FaultCode::STALL));
  CHECK_GE(k, 25);
  REQUIRE(r.ctl.pop_fault(e));
  CHECK(e.code == FaultCode::STALL);
  CHECK_EQ(e.joint, 4);
  CHECK_EQ(r.ctl.disabled(), 1U << 4);
  r.step();
  CHECK_EQ(r.motors.last.effort[4], 0);
  CHECK_EQ(r.motors.last.enabled & (1U << 4), 0U);
  r.pos[3] = 3000;
  r.step();
  CHECK_NE(r.motors.last.effort[3], 0);  // the others still run
  r.ctl.clear_faults(1U << static_cast<unsigned>(FaultCode::STALL));
  r.step();
  CHECK_NE(r.motors.last.effort[4], 0);
}

TEST_CASE("controller: a joint that moves while saturated is not stalled") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(19000);
  for (int k = 0; k < 200; ++k) {
    r.step();
    for (int16_t& p : r.pos) {
      p = static_cast<int16_t>(p + (p < 16000 ? 40 : 0));  // 10 mm/s, far behind its target
    }
  }
  CHECK_FALSE(r.has_fault(FaultCode::STALL));
}

TEST_CASE("controller: readings out of range or missing switch their joint off") {
  Rig r;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.pos[2] = 25000;  // open wiper
  r.step();
  CHECK(r.has_fault(FaultCode::ADC_RANGE));
  CHECK_EQ(r.ctl.disabled(), 1U << 2);
  FaultEvent e{};
  REQUIRE(r.ctl.pop_fault(e));
  CHECK_EQ(e.joint, 2);
  CHECK_EQ(e.detail, 25000);
  // Joint 7 stops answering: two misses are tolerated, the third is a fault.
  const uint16_t without7 = static_cast<uint16_t>(0x0FFF & ~(1U << 7));
  r.step(without7);
  r.step(without7);
  CHECK_FALSE(r.has_fault(FaultCode::ADC_TIMEOUT));
  CHECK_EQ(r.motors.last.effort[7], 0);  // no reading, no drive
  r.step(without7);
  CHECK(r.has_fault(FaultCode::ADC_TIMEOUT));
  CHECK_EQ(r.ctl.disabled(), (1U << 2) | (1U << 7));
}

TEST_CASE("controller: past a limit a motor is never pushed further out") {
  ControllerConfig c = config(400);
  for (uint8_t i = 0; i < kJoints; ++i) {
    c.kff[i] = 1000;  // a large feed-forward that would push on
  }
  Rig r(c);
  r.pos[0] = 18900;
  r.step();
  REQUIRE(r.ctl.set_mode(Mode::POSITION, r.now, r.motors) == Error::NONE);
  r.targets(19000);
  r.pos[0] = 19000;  // at the limit while the target still moves up
  r.step();
  CHECK_LE(r.motors.last.effort[0], 0);
}

TEST_CASE("controller: random requests never produce a target outside limits or a slew violation") {
  test_util::Rng rng(12345);
  Rig r;
  int16_t prev[kJoints];
  bool have_prev = false;
  test_util::FirstFail target_low, target_high, effort_range, effort_off, slew;
  for (int k = 0; k < 3000; ++k) {
    const uint32_t x = rng.next();
    switch (x % 16U) {
      case 0: r.ctl.set_mode(static_cast<Mode>((x >> 8) % 4U), r.now, r.motors); break;
      case 1: r.ctl.clear_faults(static_cast<uint16_t>(x >> 8)); break;
      default: {
        int16_t t[kJoints];
        for (int16_t& v : t) {
          v = static_cast<int16_t>(rng.next());
        }
        r.ctl.set_targets((x & 0x100U) != 0U ? Port::HOST : Port::TWIN, t, r.now);
        break;
      }
    }
    for (int16_t& p : r.pos) {
      p = static_cast<int16_t>(static_cast<int32_t>(rng.next() % 24000U) - 2000);
    }
    r.step(static_cast<uint16_t>(rng.next() | 0x0F0FU));
    const MotorCommand& c = r.motors.last;
    const bool active = c.mode == Mode::POSITION || c.mode == Mode::TWIN;
    for (uint8_t i = 0; i < kJoints; ++i) {
      target_low.note(c.target_um[i] >= 1000, k, i);
      target_high.note(c.target_um[i] <= 19000, k, i);
      effort_range.note(c.effort[i] <= 1000 && c.effort[i] >= -1000, k, i);
      if (!active || (c.enabled & (1U << i)) == 0U) {
        effort_off.note(c.effort[i] == 0, k, i);
      }
      if (have_prev && active) {
        const int32_t d = static_cast<int32_t>(c.target_um[i]) - prev[i];
        slew.note((d < 0 ? -d : d) <= 201, k, i);
      }
      prev[i] = c.target_um[i];
    }
    have_prev = active;
  }
  // The first failing step and joint, if any (-1: none).
  CHECK_EQ(target_low.at, -1L);
  CHECK_EQ(target_high.at, -1L);
  CHECK_EQ(effort_range.at, -1L);
  CHECK_EQ(effort_off.at, -1L);
  CHECK_EQ(slew.at, -1L);
  CHECK_EQ(slew.item, -1L);
}

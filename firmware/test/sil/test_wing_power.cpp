// A motor wing that loses power comes back: the virtual DeltaHand (the real App,
// drivers and controller on the chip models) in POSITION mode, one wing's supply cut
// mid-run and restored, through the host link as the SDK sees it. Built into
// tilde_tests_deltahand_sim (firmware/sim/deltahand/CMakeLists.txt).
#include <doctest/doctest.h>

#include <stdint.h>

#include <vector>

#include "board.hpp"
#include "link/host_link.hpp"
#include "protocol/frame.hpp"

using namespace tilde;

namespace {

constexpr uint64_t kMs = 1000000ULL;
constexpr uint8_t kWing = 1;  // 0x61: joints 4..7
constexpr int32_t kNackAddr = 65536 * static_cast<int32_t>(hal::I2cStatus::NACK_ADDR);
constexpr uint16_t kLostBit = 1U << static_cast<unsigned>(proto::FaultCode::MOTOR_BOARD_LOST);

// The host end of the USB link, and the board's clock in slices.
struct Rig {
  sim::Trace trace;
  sim::Board b;
  proto::StreamDecoder rx;
  uint16_t seq = 0;
  std::vector<proto::Fault> faults;
  proto::JointState state{};
  int16_t target = 12000;  // what the host asks of every joint, every 4 ms

  static sim::BoardOptions options() {
    sim::BoardOptions o;
    o.plant.pot_noise_v = 0.0;
    return o;
  }
  Rig() : b(options(), trace) { b.power_on(); }

  template <typename M>
  void send(const M& m) {
    uint8_t buf[proto::kMaxFrame + 8];
    const size_t n = proto::encode_message(m, seq++, buf, sizeof buf);
    b.host_input(buf, n);
  }
  void receive() {
    std::vector<uint8_t>& out = b.host_output();
    feed_frames(rx, out.data(), out.size(), [this](const proto::FrameView& f) {
      if (f.id == proto::Fault::kId) {
        proto::Fault m{};
        REQUIRE(proto::unpack(f.payload, f.len, m));
        faults.push_back(m);
      } else if (f.id == proto::JointState::kId) {
        REQUIRE(proto::unpack(f.payload, f.len, state));
      }
    });
    out.clear();
  }
  // One 4 ms slice: the host's targets, then the board.
  void slice() {
    proto::SetTargets t{};
    for (int16_t& x : t.target_um) {
      x = target;
    }
    send(t);
    b.run_until(b.now_ns() + 4 * kMs);
    receive();
  }
  bool all_off() const {
    for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
      if (b.drive(j) != 0.0) {
        return false;
      }
    }
    return true;
  }
  double pos_um(uint8_t j) const { return b.plant(j).position_mm() * 1000.0; }
  // Up to `max` slices until the driver has a board down (down) or none (up).
  int slices_until(bool down, int max) {
    int n = 0;
    while ((b.motors().boards_down() != 0U) != down && n < max) {
      slice();
      ++n;
    }
    return n;
  }
};

}  // namespace

TEST_CASE("wing power: cut mid-run in POSITION: one fault naming it, nothing driven, set up again, no jump") {
  Rig r;
  r.b.run_until(20 * kMs);
  r.send(proto::SetMode{static_cast<uint8_t>(proto::Mode::POSITION)});
  for (int k = 0; k < 100; ++k) {  // 0.4 s: every joint from 10 to 12 mm
    r.slice();
  }
  REQUIRE(r.b.app().controller().mode() == proto::Mode::POSITION);
  for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
    REQUIRE(r.pos_um(j) == doctest::Approx(12000).epsilon(0.01));
  }
  r.target = 13000;  // moving when the supply goes
  r.slice();
  REQUIRE_FALSE(r.all_off());

  // Off: found at the next transaction to it (a write, or the MODE1 check at the
  // latest, every 12 control steps), and from then on no motor of the hand driven.
  r.b.set_motor_power(kWing, false);
  const int found = r.slices_until(true, 20);
  CHECK_LE(found, 13);
  CHECK_EQ(r.b.motors().boards_down(), 1U << kWing);
  r.slice();  // the cut and the coasting writes are through
  CHECK(r.all_off());
  for (int k = 0; k < 75; ++k) {  // 0.3 s down, retried every 100 ms
    r.slice();
    REQUIRE(r.all_off());
    if (k == 10) {
      r.b.plant(5).place(9.0);  // pushed while unpowered
    }
  }
  REQUIRE_EQ(r.faults.size(), 1U);
  CHECK_EQ(r.faults[0].fault, static_cast<uint8_t>(proto::FaultCode::MOTOR_BOARD_LOST));
  CHECK_EQ(r.faults[0].joint, control::kNoJoint);
  CHECK_EQ(r.faults[0].detail, 0x61 + kNackAddr);
  CHECK((r.state.fault_flags & kLostBit) != 0U);
  CHECK(r.b.app().controller().mode() == proto::Mode::POSITION);  // still, held off
  // Cleared while still down: the cause is there, so it is raised again at once.
  r.send(proto::FaultClear{kLostBit});
  r.slice();
  REQUIRE_EQ(r.faults.size(), 2U);
  CHECK_EQ(r.faults[1].detail, 0x61 + kNackAddr);
  CHECK((r.state.fault_flags & kLostBit) != 0U);
  CHECK(r.all_off());

  // On: the chip in its power-on state; set up at the next retry, nothing driven
  // meanwhile, then MODE1, PRE_SCALE and MODE2 as the setup writes them.
  r.b.set_motor_power(kWing, true);
  CHECK_EQ(r.b.motor_wing(kWing).reg(0x00), 0x11);
  std::vector<int16_t> at_resume;
  const uint32_t steps_before = r.b.app().control_steps();
  int k = 0;
  while (r.b.motors().boards_down() != 0U && k < 40) {
    r.slice();
    REQUIRE(r.all_off());
    ++k;
  }
  CHECK_LE(k, 36);  // 25 steps at most to the retry, 9 for the sequence
  CHECK_GT(r.b.app().control_steps() - steps_before, 9U);
  CHECK_EQ(r.b.motor_wing(kWing).reg(0x00), 0x20);
  CHECK_EQ(r.b.motor_wing(kWing).reg(0xFE), 3);
  CHECK_EQ(r.b.motor_wing(kWing).reg(0x01), 0x04);
  // The first step after: the targets where the joints are (joint 5 where it was
  // pushed), not where they were commanded before.
  const uint32_t at = r.b.app().control_steps();
  while (r.b.app().control_steps() == at) {
    r.b.run_until(r.b.now_ns() + 100000ULL);
  }
  const control::MotorCommand& c = r.b.checker().last();
  const int16_t* pos = r.b.app().controller().position_um();
  CHECK(pos[5] == doctest::Approx(9000).epsilon(0.005));
  for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
    CHECK_EQ(c.target_um[j], pos[j]);
    CHECK_EQ(c.effort[j], 0);
  }
  // And on from there, slewed (the checker sees every step), to the host's target.
  for (int n = 0; n < 150; ++n) {
    r.slice();
  }
  for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
    CHECK(r.pos_um(j) == doctest::Approx(13000).epsilon(0.01));
  }
  CHECK_EQ(r.faults.size(), 2U);  // no stall, no watchdog: the one loss (and its re-raise)
  CHECK((r.state.fault_flags & kLostBit) != 0U);  // latched until the host clears it
  CHECK_EQ(r.b.checker().violations(), 0U);
  CHECK_EQ(r.b.motors().losses(kWing), 1);
  // Cleared once it is up: gone for good.
  r.send(proto::FaultClear{kLostBit});
  for (int n = 0; n < 10; ++n) {
    r.slice();
  }
  CHECK_EQ(r.state.fault_flags, 0U);
  CHECK_EQ(r.faults.size(), 2U);
}

TEST_CASE("wing power: a glitch too short to NACK is told by MODE1 (0x11) and set up again") {
  Rig r;
  r.b.run_until(20 * kMs);
  r.send(proto::SetMode{static_cast<uint8_t>(proto::Mode::POSITION)});
  for (int k = 0; k < 100; ++k) {
    r.slice();
  }
  r.b.set_motor_power(kWing, false);
  r.b.set_motor_power(kWing, true);
  const int found = r.slices_until(true, 20);
  CHECK_LE(found, 13);
  REQUIRE_EQ(r.faults.size(), 0U);
  r.slice();
  REQUIRE_EQ(r.faults.size(), 1U);
  CHECK_EQ(r.faults[0].detail, 0x61 + 256 * 0x11);  // it answered: MODE1 as after power-on
  CHECK(r.all_off());
  CHECK_LE(r.slices_until(false, 40), 10);  // set up at once: it answers
  r.target = 14000;
  for (int n = 0; n < 150; ++n) {
    r.slice();
  }
  for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
    CHECK(r.pos_um(j) == doctest::Approx(14000).epsilon(0.01));
  }
  CHECK_EQ(r.faults.size(), 1U);
  CHECK_EQ(r.b.checker().violations(), 0U);
}

// Benchmark regions for the emulated Cortex-M0; see bench.hpp for the rules and
// for exactly what is counted. Add a region: write `void fn(void* ctx)`, prepare
// its inputs here, call tilde_bench::run("<area>.<name>", fn, &ctx), then check
// the result. tools/m0_count.py prints "BENCH <name> <count> instructions".
#include <stddef.h>
#include <stdint.h>

#include "bench.hpp"
#include "protocol/frame.hpp"
#include "protocol/messages.gen.hpp"
#include "control/controller.hpp"
#include "control/pid.hpp"

namespace {

using namespace tilde::proto;

// ---- protocol.m0_decode_instructions ---------------------------------------
// One JOINT_STATE frame, COBS-encoded with its 0x00 delimiter, fed whole into a
// StreamDecoder until it reports a frame, then unpacked into a JointState. The
// decoder is constructed outside the region and has already decoded one frame
// (reused, at a frame boundary), as on the board's receive path.
constexpr uint16_t kDecodeSeq = 0xBEEFU;

struct DecodeCtx {
  const uint8_t* wire;
  size_t wire_len;
  StreamDecoder* decoder;
  JointState out;
  uint16_t seq;
  bool ok;
};

__attribute__((noipa)) void region_decode(void* p) {
  DecodeCtx& c = *static_cast<DecodeCtx*>(p);
  FrameView view{};
  bool got = false;
  size_t off = 0;
  while (!got && off < c.wire_len) {
    const size_t used = c.decoder->feed(c.wire + off, c.wire_len - off, view, got);
    if (used == 0) {
      break;
    }
    off += used;
  }
  c.seq = view.seq;
  c.ok = got && view.id == JointState::kId && unpack(view.payload, view.len, c.out);
}

JointState make_joint_state() {
  JointState m{};
  m.mcu_time_us = 123456789UL;
  for (size_t i = 0; i < kJoints; ++i) {
    const int32_t k = static_cast<int32_t>(i);
    const int32_t pos = 1000 + k * 1637;                               // 1000 .. 19007 um
    const int32_t err = (i % 2U == 0U) ? 150 - k * 37 : -210 + k * 23;  // target - position
    m.position_um[i] = static_cast<int16_t>(pos);
    m.target_um[i] = static_cast<int16_t>(pos + err);
    m.effort[i] = static_cast<int16_t>((i % 3U == 0U ? -1 : 1) * (97 + k * 71));  // +-97 .. 878
  }
  m.mode = static_cast<uint8_t>(Mode::POSITION);
  m.fault_flags = static_cast<uint16_t>((1U << static_cast<unsigned>(FaultCode::STALL)) |
                                        (1U << static_cast<unsigned>(FaultCode::CALIBRATION_DEFAULTS)));
  return m;
}

bool same(const JointState& a, const JointState& b) {
  if (a.mcu_time_us != b.mcu_time_us || a.mode != b.mode || a.fault_flags != b.fault_flags) {
    return false;
  }
  for (size_t i = 0; i < kJoints; ++i) {
    if (a.position_um[i] != b.position_um[i] || a.target_um[i] != b.target_um[i] ||
        a.effort[i] != b.effort[i]) {
      return false;
    }
  }
  return true;
}

void bench_decode() {
  static const char kName[] = "protocol.m0_decode_instructions";
  const JointState in = make_joint_state();
  static uint8_t wire[kMaxWireFrame];
  const size_t n = encode_message(in, kDecodeSeq, wire, sizeof wire);
  if (n == 0) {
    tilde_bench::fail("protocol.m0_decode_instructions: encode_message failed");
    return;
  }
  static StreamDecoder decoder;
  DecodeCtx warm{wire, n, &decoder, JointState{}, 0, false};
  region_decode(&warm);  // not measured: leaves the decoder used, at a frame boundary
  DecodeCtx ctx{wire, n, &decoder, JointState{}, 0, false};
  tilde_bench::run(kName, region_decode, &ctx);
  if (!warm.ok || !ctx.ok || ctx.seq != kDecodeSeq || !same(ctx.out, in) ||
      decoder.counters().frames != 2U || decoder.counters().errors() != 0U) {
    tilde_bench::fail("protocol.m0_decode_instructions: decoded frame differs");
  }
}

// ---- control.m0_pid12_instructions ------------------------------------------
// One PID step for each of the 12 actuators, with realistic errors and motion and
// the paper's full PID gains (P 350, I 0.1, D 3.75 in its units, here permille/mm,
// permille/(mm*s), permille*s/mm/1000), at 500 Hz. Safety is not part of it yet.
struct PidCtx {
  tilde::control::Pid pid[kJoints];
  int16_t target[kJoints];
  int16_t position[kJoints];
  int16_t effort[kJoints];
};

__attribute__((noipa)) void region_pid12(void* p) {
  PidCtx& c = *static_cast<PidCtx*>(p);
  for (size_t i = 0; i < kJoints; ++i) {
    c.effort[i] = c.pid[i].step(c.target[i], c.position[i]);
  }
}

void bench_pid() {
  static PidCtx ctx;
  for (size_t i = 0; i < kJoints; ++i) {
    ctx.pid[i].configure(tilde::control::PidGains{350, 100, 3750, 20, 1000}, 500);
    ctx.pid[i].reset(static_cast<int16_t>(5000 + 100 * static_cast<int>(i)));
    ctx.target[i] = static_cast<int16_t>(5000 + 137 * static_cast<int>(i));
    ctx.position[i] = static_cast<int16_t>(5000 + 100 * static_cast<int>(i) + (i % 2U == 0U ? 7 : -9));
  }
  tilde_bench::run("control.m0_pid12_instructions", region_pid12, &ctx);
  for (size_t i = 0; i < kJoints; ++i) {
    if (ctx.effort[i] < -1000 || ctx.effort[i] > 1000) {
      tilde_bench::fail("control.m0_pid12_instructions: effort out of range");
    }
  }
  if (ctx.effort[5] <= 0) {
    tilde_bench::fail("control.m0_pid12_instructions: wrong sign");
  }
}

// ---- deltahand.m0_step_instructions ------------------------------------------
// One whole control step of the DeltaHand for its 12 joints: readings checked
// (range, misses), the watchdog, the slew limit, PID (the paper's full gains) plus
// velocity feed-forward, output limit, the position guard and stall detection, and
// the MotorCommand handed to the driver interface (a no-op sink here: the register
// encoding belongs to the driver). POSITION mode at 250 Hz, every joint tracking a
// moving target, some saturated (their stall windows running).
class NullMotors : public tilde::control::MotorOutput {
 public:
  void write(const tilde::control::MotorCommand& c) override { last = &c; }
  bool flush_step() override { return false; }
  bool flush_pending() const override { return false; }
  const tilde::control::MotorCommand* last = nullptr;
};

struct StepCtx {
  tilde::control::Controller ctl;
  NullMotors motors;
  int16_t pos[kJoints];
  uint32_t now;
};

__attribute__((noipa)) void region_step(void* p) {
  StepCtx& c = *static_cast<StepCtx*>(p);
  c.ctl.step(c.pos, 0x0FFF, c.now, c.motors);
}

void bench_step() {
  static StepCtx ctx;
  tilde::control::ControllerConfig cfg{};
  for (size_t i = 0; i < kJoints; ++i) {
    cfg.gains[i] = tilde::control::PidGains{350, 100, 3750, 20, 1000};
    cfg.kff[i] = 36;
    cfg.min_um[i] = 1000;
    cfg.max_um[i] = 19000;
  }
  cfg.slew_um_per_s = 50000;
  cfg.rate_hz = 250;
  cfg.watchdog_ms = 200;
  cfg.watchdog_stop = false;
  cfg.stall_ms = 500;
  cfg.stall_effort = 900;
  cfg.stall_motion_um = 200;
  ctx.ctl.configure(cfg);
  for (size_t i = 0; i < kJoints; ++i) {
    ctx.pos[i] = static_cast<int16_t>(4000 + 700 * static_cast<int>(i));
  }
  ctx.now = 4000;
  ctx.ctl.step(ctx.pos, 0x0FFF, ctx.now, ctx.motors);  // first reading
  if (ctx.ctl.set_mode(Mode::POSITION, ctx.now, ctx.motors) != tilde::proto::Error::NONE) {
    tilde_bench::fail("deltahand.m0_step_instructions: cannot enter POSITION");
    return;
  }
  int16_t t[kJoints];
  for (size_t i = 0; i < kJoints; ++i) {
    // Half the joints far from their targets (saturated, slewing), half close.
    t[i] = static_cast<int16_t>(ctx.pos[i] + (i % 2U == 0U ? 6000 : 150));
  }
  for (int k = 0; k < 3; ++k) {  // a few steps in, so slew and stall windows are running
    ctx.now += 4000;
    ctx.ctl.set_targets(Port::HOST, t, ctx.now);
    ctx.ctl.step(ctx.pos, 0x0FFF, ctx.now, ctx.motors);
    for (size_t i = 0; i < kJoints; ++i) {
      ctx.pos[i] = static_cast<int16_t>(ctx.pos[i] + 15);
    }
  }
  ctx.now += 4000;
  ctx.ctl.set_targets(Port::HOST, t, ctx.now);
  tilde_bench::run("deltahand.m0_step_instructions", region_step, &ctx);
  const tilde::control::MotorCommand* c = ctx.motors.last;
  // Joint 0 after four slewed steps: its start plus 4 x 200 um, still driven outward.
  if (c == nullptr || c->mode != Mode::POSITION || c->effort[0] <= 0 || c->target_um[0] != 4000 + 4 * 200 ||
      ctx.ctl.fault_flags() != 0U) {
    tilde_bench::fail("deltahand.m0_step_instructions: unexpected command");
  }
}

}  // namespace

void tilde_bench_regions() {
  bench_decode();
  bench_pid();
  bench_step();
}

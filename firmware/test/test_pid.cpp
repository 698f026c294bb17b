#include "check.hpp"
#include "control/pid.hpp"
#include "test_util.hpp"

using tilde::control::Pid;
using tilde::control::PidGains;

namespace {

Pid make(int32_t kp, int32_t ki, int32_t kd, uint16_t deadband = 0, uint16_t max_effort = 1000, uint16_t hz = 1000) {
  Pid pid;
  pid.configure(PidGains{kp, ki, kd, deadband, max_effort}, hz);
  pid.reset(0);
  return pid;
}

int abs_i(int v) { return v < 0 ? -v : v; }

}  // namespace

TEST_CASE("pid: P is error in mm times KP, limited to the maximum effort") {
  Pid pid = make(400, 0, 0);
  CHECK_EQ(pid.step(1000, 0), 400);
  CHECK_EQ(pid.step(-1000, 0), -400);
  CHECK_EQ(pid.step(2500, 0), 1000);
  CHECK_EQ(pid.step(20000, -20000), 1000);  // far beyond saturation: no overflow
  Pid limited = make(400, 0, 0, 0, 300);
  CHECK_EQ(limited.step(5000, 0), 300);
  CHECK_EQ(limited.step(-5000, 0), -300);
}

TEST_CASE("pid: the deadband gives no output and holds the integrator") {
  Pid pid = make(400, 1000, 0, 20);
  CHECK_EQ(pid.step(15, 0), 0);
  CHECK_EQ(pid.step(-20, 0), 0);
  CHECK_EQ(pid.integral_q16(), 0);
  CHECK_EQ(pid.step(25, 0), 10);  // 25 um x 400 permille/mm = 10
}

TEST_CASE("pid: I ramps at KI x error per second") {
  Pid pid = make(0, 1000, 0, 0, 1000, 100);  // 1000 permille/(mm*s), 100 Hz
  int16_t u = 0;
  for (int k = 0; k < 100; ++k) {
    u = pid.step(100, 0);  // 0.1 mm for 1 s -> 100 permille
  }
  CHECK_GE(u, 99);
  CHECK_LE(u, 101);
}

TEST_CASE("pid: anti-windup keeps the integrator from charging while saturated") {
  Pid pid = make(400, 20000, 0);
  test_util::FirstFail saturated;
  for (int k = 0; k < 5000; ++k) {
    saturated.note(pid.step(10000, 0) == 1000, k);
  }
  CHECK_EQ(saturated.at, -1L);
  // The error reverses: the output must follow within a few steps, not unwind for seconds.
  int steps = 0;
  while (pid.step(0, 1000) > 0 && steps < 1000) {
    ++steps;
  }
  CHECK_LT(steps, 60);
}

TEST_CASE("pid: D acts on the measurement, not on target steps") {
  Pid pid = make(0, 0, 2000);  // 2000 permille*s/mm/1000 = 2 permille per mm/s
  CHECK_EQ(pid.step(0, 0), 0);
  CHECK_EQ(pid.step(15000, 0), 0);  // a target step: no kick
  // Moving at 100 um per 1 ms step = 100 mm/s -> -200 permille.
  CHECK_EQ(pid.step(15000, 100), -200);
  CHECK_EQ(pid.step(15000, 200), -200);
  CHECK_EQ(pid.step(15000, 20000), -1000);  // saturated, no overflow
}

TEST_CASE("pid: extreme gains and errors never overflow or leave the limit") {
  Pid pid = make(100000, 100000, 100000, 0, 1000, 2500);
  test_util::Rng rng(17U);
  test_util::FirstFail within;
  for (int k = 0; k < 2000; ++k) {
    const int16_t t = static_cast<int16_t>(static_cast<int32_t>(rng.next() % 40001U) - 20000);
    const int16_t x = static_cast<int16_t>(static_cast<int32_t>(rng.next() % 40001U) - 20000);
    const int16_t u = pid.step(t, x);
    within.note(abs_i(u) <= 1000, k);
  }
  CHECK_EQ(within.at, -1L);
}

TEST_CASE("pid: matches a floating-point reference within one permille") {
  const int32_t kp = 350;
  const int32_t ki = 3000;
  const int32_t kd = 3750;
  const int hz = 500;
  Pid pid = make(kp, ki, kd, 0, 1000, static_cast<uint16_t>(hz));
  test_util::Rng rng(3U);
  float integ = 0.0F;
  int16_t prev = 0;
  int16_t x = 0;
  int worst = 0;
  for (int k = 0; k < 400; ++k) {
    const int16_t t = static_cast<int16_t>(5000 + static_cast<int32_t>(rng.next() % 200U));
    x = static_cast<int16_t>(x + static_cast<int16_t>(static_cast<int32_t>(rng.next() % 41U) - 20));
    const float e = static_cast<float>(t - x) / 1000.0F;  // mm
    const float v = static_cast<float>(x - prev) / 1000.0F * static_cast<float>(hz);  // mm/s
    prev = x;
    const float p = static_cast<float>(kp) * e;
    const float d = -static_cast<float>(kd) / 1000.0F * v;
    const float trial = integ + static_cast<float>(ki) * e / static_cast<float>(hz);
    const float clamped = trial > 1000.0F ? 1000.0F : (trial < -1000.0F ? -1000.0F : trial);
    const float total = p + d + clamped;
    if (!((total > 1000.0F && e > 0.0F) || (total < -1000.0F && e < 0.0F))) {
      integ = clamped;
    }
    float want = p + d + integ;
    want = want > 1000.0F ? 1000.0F : (want < -1000.0F ? -1000.0F : want);
    const int16_t got = pid.step(t, x);
    const int diff = abs_i(static_cast<int>(got) - static_cast<int>(want + (want >= 0.0F ? 0.5F : -0.5F)));
    worst = diff > worst ? diff : worst;
  }
  CHECK_LE(worst, 1);
}

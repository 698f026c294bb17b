// The actuator plant of the virtual DeltaHand (firmware/sim/models/actuator_plant.hpp).
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "models/actuator_plant.hpp"

using tilde::sim::ActuatorParams;
using tilde::sim::ActuatorPlant;

namespace {

constexpr uint64_t kMs = 1000000ULL;

ActuatorParams quiet() {
  ActuatorParams p;
  p.pot_noise_v = 0.0;
  return p;
}

}  // namespace

TEST_CASE("plant: below the dead zone the motor does not move") {
  ActuatorPlant a(quiet());
  a.advance_to(500 * kMs, 0.08);
  CHECK(a.position_mm() == doctest::Approx(10.0));
  a.advance_to(1000 * kMs, -0.079);
  CHECK(a.position_mm() == doctest::Approx(10.0));
  CHECK(a.velocity_mm_s() == 0.0);
  // Just above it, it creeps: (0.10 - 0.08) / 0.92 of vmax.
  a.advance_to(2000 * kMs, 0.10);
  const double v = 28.0 * 0.02 / 0.92;
  CHECK(a.velocity_mm_s() == doctest::Approx(v).epsilon(1e-6));
  CHECK(a.position_mm() > 10.0 + 0.9 * v - 0.02);
}

TEST_CASE("plant: speed saturates at vmax with a first-order lag") {
  ActuatorParams p = quiet();
  p.start_mm = 0.0;
  ActuatorPlant a(p);
  a.advance_to(10 * kMs, 1.0);  // one time constant
  CHECK(a.velocity_mm_s() == doctest::Approx(28.0 * (1.0 - std::exp(-1.0))).epsilon(0.01));
  a.advance_to(100 * kMs, 1.0);
  CHECK(a.velocity_mm_s() == doctest::Approx(28.0).epsilon(1e-4));
  const double x0 = a.position_mm();
  a.advance_to(300 * kMs, 3.0);  // drives beyond 1 are clamped to full duty
  CHECK(a.position_mm() - x0 == doctest::Approx(28.0 * 0.2).epsilon(1e-4));
  // Half duty: (0.5 - 0.08) / 0.92 of vmax, backwards.
  a.advance_to(600 * kMs, -0.5);
  CHECK(a.velocity_mm_s() == doctest::Approx(-28.0 * 0.42 / 0.92).epsilon(1e-4));
}

TEST_CASE("plant: hard end stops at 0 and the stroke") {
  ActuatorPlant a(quiet());
  a.advance_to(1000 * kMs, 1.0);
  CHECK(a.position_mm() == 20.0);
  CHECK(a.velocity_mm_s() == 0.0);
  CHECK(a.stalled());
  CHECK(a.motor_mm() <= 20.0 + 0.015 + 1e-12);
  a.advance_to(2000 * kMs, 0.0);
  CHECK_FALSE(a.stalled());
  a.advance_to(4000 * kMs, -1.0);
  CHECK(a.position_mm() == 0.0);
  CHECK(a.stalled());
  // Leaving an end stop takes no longer than the play: it was not wound past it.
  a.advance_to(4100 * kMs, 1.0);
  CHECK(a.position_mm() > 1.0);
}

TEST_CASE("plant: backlash, the output moves only once the play is taken up") {
  ActuatorParams p = quiet();
  p.tau_s = 0.0;           // no lag: exact distances
  p.vmax_mm_s = 10.0;      // 10 um per ms at full duty
  p.dead_zone = 0.0;
  p.backlash_mm = 0.040;   // 20 um either side of centre
  ActuatorPlant a(p);
  a.advance_to(1 * kMs, 1.0);  // motor side 10 um: inside the play
  CHECK(a.motor_mm() == doctest::Approx(10.010));
  CHECK(a.position_mm() == 10.0);
  a.advance_to(3 * kMs, 1.0);  // motor 30 um: output follows 20 um behind
  CHECK(a.position_mm() == doctest::Approx(10.010));
  // Reversing: 40 um of motor travel before the output moves back.
  a.advance_to(6 * kMs, -1.0);
  CHECK(a.motor_mm() == doctest::Approx(10.000));
  CHECK(a.position_mm() == doctest::Approx(10.010));
  a.advance_to(8 * kMs, -1.0);
  CHECK(a.motor_mm() == doctest::Approx(9.980));
  CHECK(a.position_mm() == doctest::Approx(10.000));
}

TEST_CASE("plant: an obstacle stops the output from the side it is on") {
  ActuatorPlant a(quiet());
  a.set_block(12.5);
  a.advance_to(1000 * kMs, 1.0);
  CHECK(a.position_mm() == 12.5);
  CHECK(a.stalled());
  a.advance_to(1100 * kMs, -1.0);  // free to go back
  CHECK(a.position_mm() < 12.5);
  CHECK_FALSE(a.stalled());
  a.clear_block();
  a.advance_to(3000 * kMs, 1.0);
  CHECK(a.position_mm() == 20.0);
  a.set_block(15.0);  // now above the obstacle: cannot pass it downwards
  a.advance_to(5000 * kMs, -1.0);
  CHECK(a.position_mm() == 15.0);
  CHECK(a.stalled());
}

TEST_CASE("plant: a spring load slows the motor and can stall it") {
  ActuatorParams p = quiet();
  p.start_mm = 0.0;
  ActuatorPlant a(p);
  a.set_load(2.8, 0.0);  // full duty stalls 10 mm from rest
  a.advance_to(3000 * kMs, 1.0);
  CHECK(a.position_mm() == doctest::Approx(10.0).epsilon(0.01));
  CHECK(a.velocity_mm_s() == doctest::Approx(0.0).epsilon(0.01));
  // Not back-drivable: with the drive off it stays where it stalled.
  const double held = a.position_mm();
  a.advance_to(4000 * kMs, 0.0);
  CHECK(a.position_mm() == doctest::Approx(held).epsilon(1e-3));
  // Half duty stalls where L * d = v_free.
  a.advance_to(6000 * kMs, -1.0);
  a.advance_to(9000 * kMs, 0.5);
  CHECK(a.position_mm() == doctest::Approx(28.0 * 0.42 / 0.92 / 2.8).epsilon(0.01));
}

TEST_CASE("plant: the wiper, its noise and the open-wiper fault") {
  ActuatorParams p;
  p.start_mm = 12.0;
  ActuatorPlant a(p, 7);
  double sum = 0.0;
  double sq = 0.0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const double e = a.wiper_volts() - 2.0;  // 12 mm / 6
    sum += e;
    sq += e * e;
  }
  CHECK(std::fabs(sum / n) < 5e-5);
  CHECK(std::sqrt(sq / n) == doctest::Approx(0.001).epsilon(0.03));
  CHECK(a.wiper_volts_clean() == doctest::Approx(2.0));
  // 20 mm is 3.333 V: 1666.7 counts of 2 mV, 12 um per count.
  a.place(20.0);
  CHECK(a.wiper_volts_clean() / 0.002 * 12.0 == doctest::Approx(20000.0));
  a.set_pot_open(true);
  CHECK(a.wiper_volts() == 5.0);
  a.set_pot_open(false);
  CHECK(std::fabs(a.wiper_volts() - 3.3333) < 0.01);
}

TEST_CASE("plant: the same seed gives the same run, another seed another noise") {
  auto run = [](uint64_t seed) {
    ActuatorPlant a(ActuatorParams(), seed);
    std::vector<double> out;
    for (int i = 1; i <= 400; ++i) {
      a.advance_to(static_cast<uint64_t>(i) * 250000U, std::sin(i * 0.05));
      out.push_back(a.wiper_volts());
    }
    return out;
  };
  CHECK(run(42) == run(42));
  CHECK(run(42) != run(43));
}

TEST_CASE("plant: results do not depend on how time is sliced") {
  ActuatorParams p;
  p.backlash_mm = 0.05;
  p.load_per_s = 1.0;
  p.load_rest_mm = 5.0;
  ActuatorPlant coarse(p, 3);
  ActuatorPlant fine(p, 3);
  uint64_t t = 0;
  uint64_t seg = 0;
  for (int k = 0; k < 60; ++k) {
    const double drive = (k % 3 == 0) ? 0.9 : (k % 3 == 1 ? -0.6 : 0.05);
    seg += 20 * kMs;  // drive changes on the grid: both see them at the same point
    coarse.advance_to(seg, drive);
    while (t < seg) {
      t += 7 * 1000 + static_cast<uint64_t>(k) * 13;  // odd slices, not on the grid
      fine.advance_to(t < seg ? t : seg, drive);
    }
    t = seg;
    CHECK(fine.position_mm() == coarse.position_mm());
    CHECK(fine.motor_mm() == coarse.motor_mm());
    CHECK(fine.velocity_mm_s() == coarse.velocity_mm_s());
    CHECK(fine.time_ns() == coarse.time_ns());
  }
  CHECK(coarse.steps() == 60 * 400);
}

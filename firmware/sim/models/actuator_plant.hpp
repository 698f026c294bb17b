// A DeltaHand actuator as the virtual DeltaHand sees it: a small DC gear motor
// driving a lead screw (Actuonix PQ12-P class: 20 mm stroke, 30:1 gearing, a
// linear potentiometer on the output rod), from the TB6612's signed PWM duty to
// the wiper voltage the ADS1015 samples. Host-only (double, <random>-free but seeded).
//
// The model, per internal substep (fixed, so results never depend on how a caller
// slices time):
//
//   u      = drive, clamped to -1..1 (PWM duty, sign = direction; + extends)
//   v_free = 0                                     if |u| <= dead_zone
//          = sign(u) * vmax * (|u| - u0) / (1 - u0) otherwise (u0 = dead_zone)
//   v_cmd  = v_free - load * (x - load_rest)       (only while v_free != 0; never of the
//            opposite sign to v_free: the lead screw is not back-drivable, so a load
//            stalls the motor but never pushes it back; |v_cmd| <= vmax)
//   v     += (v_cmd - v) * (1 - exp(-dt / tau))    (first-order mechanical lag)
//   m     += v * dt                                (motor side, nut position)
//   x      follows m with `backlash` of total play: it moves only once m is
//          backlash/2 past it, then stays backlash/2 behind
//   x      is held in [lo, hi]: the end stops 0..stroke, narrowed by an obstacle
//          (block_mm: from the side the output is on, it cannot pass it). At a limit
//          the motor side stops too (m within the play, v = 0 when pushing into it).
//   wiper  = x * pot_v_per_mm + N(0, pot_noise_v)  (noise drawn per reading)
//          = open_v                                (pot_open fault: the wiper reads a rail)
//
// Parameters and defaults (ActuatorParams):
//
//   | field           | default  | unit       | meaning                                                  |
//   |-----------------|----------|------------|----------------------------------------------------------|
//   | stroke_mm       | 20.0     | mm         | travel between the hard end stops (0 and stroke)         |
//   | vmax_mm_s       | 28.0     | mm/s       | no-load speed at full duty (PQ12-P 30:1 at 6 V: 28 mm/s) |
//   | dead_zone       | 0.08     | duty 0..1  | static friction: below this |duty| the motor stays put    |
//   | tau_s           | 0.010    | s          | mechanical time constant of the speed                    |
//   | backlash_mm     | 0.030    | mm         | total play between motor side and output (pot)           |
//   | load_per_s      | 0.0      | (mm/s)/mm  | spring load: speed lost per mm of deflection from rest   |
//   | load_rest_mm    | 0.0      | mm         | the spring's rest position                               |
//   | pot_v_per_mm    | 1/6      | V/mm       | wiper scale: 20 mm = 3.333 V = 1666.7 ADS1015 counts at  |
//   |                 |          |            | +-4.096 V (2 mV/count), so POS_SCALE 12000 is exact      |
//   | pot_noise_v     | 0.001    | V          | Gaussian wiper noise, sigma (0.5 count)                  |
//   | open_v          | 5.0      | V          | what an open wiper reads (pulled to the 5 V rail: full   |
//   |                 |          |            | scale, 2047 counts = 24.56 mm, an ADC range fault)       |
//   | start_mm        | 10.0     | mm         | output position at construction (play centred)           |
//   | step_ns         | 50000    | ns         | internal substep (50 us)                                 |
//
// load_per_s: with a load L and the output d mm past its rest position (against the
// motion), the motor runs L*d mm/s slower than it would unloaded; driven toward
// rest it runs L*d faster (up to vmax). A motor at full duty stalls where
// L * d = vmax: L = 2.8 stalls a full-duty motor 10 mm from rest.
//
// Time: the state lives on a grid of step_ns. advance_to(t, drive) runs every
// substep that starts before t with `drive`, so the state is at the first grid
// point at or after t (at most one substep ahead), and a drive change takes effect
// at the first grid point at or after the time it was given (at most 50 us late).
#pragma once

#include <stdint.h>

namespace tilde {
namespace sim {

struct ActuatorParams {
  double stroke_mm = 20.0;
  double vmax_mm_s = 28.0;
  double dead_zone = 0.08;
  double tau_s = 0.010;
  double backlash_mm = 0.030;
  double load_per_s = 0.0;
  double load_rest_mm = 0.0;
  double pot_v_per_mm = 1.0 / 6.0;
  double pot_noise_v = 0.001;
  double open_v = 5.0;
  double start_mm = 10.0;
  uint64_t step_ns = 50000;
};

class ActuatorPlant {
 public:
  explicit ActuatorPlant(const ActuatorParams& p = ActuatorParams(), uint64_t seed = 1);

  // Runs the model up to t_ns (absolute, since construction) with `drive` held over
  // the interval. Times at or before the current state's do nothing.
  void advance_to(uint64_t t_ns, double drive);

  // The wiper voltage now (the state's), with a fresh noise draw.
  double wiper_volts();
  // The noise-free wiper voltage (open_v while the pot is open).
  double wiper_volts_clean() const;

  double position_mm() const { return x_; }  // output (where the pot is)
  double motor_mm() const { return m_; }     // motor side of the play
  double velocity_mm_s() const { return v_; }
  double drive() const { return drive_; }  // the last drive given
  uint64_t time_ns() const { return t_ns_; }
  // True while the output sits at a limit (end stop or obstacle) and the drive
  // pushes it further: the motor is stalled.
  bool stalled() const { return stalled_; }

  // Obstacle at mm: from the side the output is on now, it cannot pass it.
  void set_block(double mm);
  void clear_block() { blocked_ = false; }
  bool blocked() const { return blocked_; }
  double block_mm() const { return block_mm_; }

  void set_load(double per_s, double rest_mm);
  void set_pot_open(bool open) { pot_open_ = open; }
  void set_open_volts(double v) { p_.open_v = v; }
  bool pot_open() const { return pot_open_; }

  // Moves the output (and the motor side, play centred) to mm at once, at rest.
  void place(double mm);

  const ActuatorParams& params() const { return p_; }
  uint64_t steps() const { return steps_; }
  uint64_t noise_draws() const { return draws_; }

 private:
  void substep(double u);
  double gauss();

  ActuatorParams p_;
  double alpha_;  // 1 - exp(-dt / tau)
  double u0_;     // the dead zone, within 0..0.999
  double dt_s_;
  double x_;
  double m_;
  double v_ = 0.0;
  double drive_ = 0.0;
  uint64_t t_ns_ = 0;
  uint64_t steps_ = 0;
  bool stalled_ = false;
  bool blocked_ = false;
  bool block_above_ = false;  // the obstacle is above the output (limits hi)
  double block_mm_ = 0.0;
  bool pot_open_ = false;
  // Noise: splitmix64-seeded xoshiro256** and Box-Muller, spelled out so a seed gives
  // the same numbers with every compiler and standard library.
  uint64_t rng_[4];
  bool have_spare_ = false;
  double spare_ = 0.0;
  uint64_t draws_ = 0;
};

}  // namespace sim
}  // namespace tilde

#include "models/actuator_plant.hpp"

#include <cmath>

namespace tilde {
namespace sim {

namespace {

uint64_t splitmix64(uint64_t& s) {
  s += 0x9E3779B97F4A7C15ULL;
  uint64_t z = s;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31U);
}

uint64_t rotl(uint64_t x, unsigned k) { return (x << k) | (x >> (64U - k)); }

double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

}  // namespace

ActuatorPlant::ActuatorPlant(const ActuatorParams& p, uint64_t seed) : p_(p) {
  if (p_.step_ns == 0U) {
    p_.step_ns = 50000U;
  }
  dt_s_ = static_cast<double>(p_.step_ns) * 1e-9;
  alpha_ = p_.tau_s > 0.0 ? 1.0 - std::exp(-dt_s_ / p_.tau_s) : 1.0;
  u0_ = clamp(p_.dead_zone, 0.0, 0.999);
  x_ = clamp(p_.start_mm, 0.0, p_.stroke_mm);
  m_ = x_;
  uint64_t s = seed;
  for (uint64_t& w : rng_) {
    w = splitmix64(s);
  }
}

void ActuatorPlant::advance_to(uint64_t t_ns, double drive) {
  drive_ = drive;
  const double u = std::isfinite(drive) ? clamp(drive, -1.0, 1.0) : 0.0;
  if (t_ns_ < t_ns && v_ == 0.0 && std::fabs(u) <= u0_) {
    // At rest and not driven past the dead zone: nothing moves, every substep would
    // leave the state as it is. Skip them (the same result, exactly).
    const uint64_t n = (t_ns - t_ns_ + p_.step_ns - 1U) / p_.step_ns;
    t_ns_ += n * p_.step_ns;
    steps_ += n;
    stalled_ = false;
    return;
  }
  while (t_ns_ < t_ns) {
    substep(u);
    t_ns_ += p_.step_ns;
    ++steps_;
  }
}

void ActuatorPlant::substep(double u) {
  // Commanded speed: dead zone, then linear up to vmax at full duty.
  const double mag = std::fabs(u);
  const double u0 = u0_;
  double v_cmd = 0.0;
  if (mag > u0) {
    const double v_free = std::copysign(p_.vmax_mm_s * (mag - u0) / (1.0 - u0), u);
    v_cmd = v_free;
    if (p_.load_per_s != 0.0) {
      v_cmd -= p_.load_per_s * (x_ - p_.load_rest_mm);
      // Not back-drivable: the load can stop the motor, never reverse it.
      if ((v_free > 0.0 && v_cmd < 0.0) || (v_free < 0.0 && v_cmd > 0.0)) {
        v_cmd = 0.0;
      }
      v_cmd = clamp(v_cmd, -p_.vmax_mm_s, p_.vmax_mm_s);
    }
  }
  v_ += (v_cmd - v_) * alpha_;
  if (v_cmd == 0.0 && std::fabs(v_) < 1e-9) {
    v_ = 0.0;  // stopped (and no denormals from an endless decay)
  }
  m_ += v_ * dt_s_;

  // Backlash: the output moves only once the play is taken up.
  const double half = 0.5 * (p_.backlash_mm > 0.0 ? p_.backlash_mm : 0.0);
  if (m_ - x_ > half) {
    x_ = m_ - half;
  } else if (x_ - m_ > half) {
    x_ = m_ + half;
  }

  // Limits on the output: the end stops, narrowed by an obstacle.
  double lo = 0.0;
  double hi = p_.stroke_mm;
  if (blocked_) {
    if (block_above_) {
      hi = block_mm_ < hi ? block_mm_ : hi;
    } else {
      lo = block_mm_ > lo ? block_mm_ : lo;
    }
  }
  stalled_ = false;
  if (x_ >= hi) {
    x_ = hi;
    if (m_ > hi + half) {
      m_ = hi + half;
    }
    if (v_ > 0.0) {
      v_ = 0.0;
    }
    stalled_ = v_cmd > 0.0;
  } else if (x_ <= lo) {
    x_ = lo;
    if (m_ < lo - half) {
      m_ = lo - half;
    }
    if (v_ < 0.0) {
      v_ = 0.0;
    }
    stalled_ = v_cmd < 0.0;
  }
}

void ActuatorPlant::set_block(double mm) {
  blocked_ = true;
  block_mm_ = mm;
  block_above_ = x_ <= mm;
}

void ActuatorPlant::set_load(double per_s, double rest_mm) {
  p_.load_per_s = per_s;
  p_.load_rest_mm = rest_mm;
}

void ActuatorPlant::place(double mm) {
  x_ = clamp(mm, 0.0, p_.stroke_mm);
  m_ = x_;
  v_ = 0.0;
  stalled_ = false;
  if (blocked_) {
    block_above_ = x_ <= block_mm_;
  }
}

double ActuatorPlant::wiper_volts_clean() const { return pot_open_ ? p_.open_v : x_ * p_.pot_v_per_mm; }

double ActuatorPlant::wiper_volts() {
  if (pot_open_) {
    return p_.open_v;
  }
  const double noise = p_.pot_noise_v > 0.0 ? p_.pot_noise_v * gauss() : 0.0;
  return x_ * p_.pot_v_per_mm + noise;
}

double ActuatorPlant::gauss() {
  ++draws_;
  if (have_spare_) {
    have_spare_ = false;
    return spare_;
  }
  // xoshiro256**, then Box-Muller on two uniforms in (0, 1].
  auto next = [this]() {
    const uint64_t result = rotl(rng_[1] * 5U, 7U) * 9U;
    const uint64_t t = rng_[1] << 17U;
    rng_[2] ^= rng_[0];
    rng_[3] ^= rng_[1];
    rng_[1] ^= rng_[2];
    rng_[0] ^= rng_[3];
    rng_[2] ^= t;
    rng_[3] = rotl(rng_[3], 45U);
    return result;
  };
  const double u1 = (static_cast<double>(next() >> 11U) + 1.0) * 0x1.0p-53;
  const double u2 = static_cast<double>(next() >> 11U) * 0x1.0p-53;
  const double r = std::sqrt(-2.0 * std::log(u1));
  const double a = 6.283185307179586 * u2;
  spare_ = r * std::sin(a);
  have_spare_ = true;
  return r * std::cos(a);
}

}  // namespace sim
}  // namespace tilde

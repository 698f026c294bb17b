#include "feather/rig.hpp"

#include <Arduino.h>
#include <Wire.h>

#include "check.hpp"
#include "deltahand_feather/board_map.hpp"

namespace feather_test {

using tilde::proto::FrameView;
using tilde::proto::StreamDecoder;

namespace {

bool g_booted = false;

uint64_t mix(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  return z ^ (z >> 27U);
}

}  // namespace

Decoded decode(const std::vector<uint8_t>& bytes) {
  Decoded d;
  StreamDecoder dec;
  size_t off = 0;
  while (off < bytes.size()) {
    FrameView f;
    bool got = false;
    off += dec.feed(bytes.data() + off, bytes.size() - off, f, got);
    if (got) {
      d.frames.push_back(Frame{f.id, f.seq, std::vector<uint8_t>(f.payload, f.payload + f.len)});
    }
  }
  d.counters = dec.counters();
  return d;
}

Rig::Rig(uint64_t start_ns, uint64_t loop_ns) : t0_ns_(start_ns), loop_ns_(loop_ns) {
  fake::set_now_ns(start_ns);
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    plants_.emplace_back(tilde::sim::ActuatorParams(), mix(j + 1U));
  }
  for (uint8_t c = 0; c < tilde::drivers::kAdcChips; ++c) {
    ads_.emplace_back([this, c](uint8_t input, uint64_t t_ns) { return wiper(c, input, t_ns); });
  }
  pca_.resize(tilde::drivers::kMotorBoards);
  Wire.detach_all();
  for (uint8_t c = 0; c < tilde::drivers::kAdcChips; ++c) {
    Wire.attach(tilde::board::kAdcAddr[c], &ads_[c]);
  }
  for (uint8_t b = 0; b < tilde::drivers::kMotorBoards; ++b) {
    Wire.attach(tilde::board::kMotorAddr[b], &pca_[b]);
  }
  Wire.set_hook(&Rig::hook, this);
}

Rig::~Rig() {
  Wire.set_hook(nullptr, nullptr);
  Wire.detach_all();
}

void Rig::boot() {
  // main.cpp's globals are built once per process; a second boot would not be one.
  REQUIRE_MESSAGE(!g_booted, "one test case per process (ctest runs them so; or pass -tc=NAME)");
  g_booted = true;
  setup();
}

void Rig::step() {
  const uint64_t t = now_ns();
  loop();
  fake::advance_ns(loop_ns_);
  const uint64_t took = now_ns() - t;
  max_loop_ns_ = took > max_loop_ns_ ? took : max_loop_ns_;
  ++loops_;
  advance_plants(now_ns());
  check_limits();
}

void Rig::run_for_ms(double ms) {
  const uint64_t end = now_ns() + static_cast<uint64_t>(ms * 1e6);
  while (now_ns() < end) {
    step();
  }
}

void Rig::host_send(const uint8_t* data, size_t n) { Serial.host_send(data, n); }

void Rig::set_mode(tilde::proto::Mode m) {
  tilde::proto::SetMode s;
  s.mode = static_cast<uint8_t>(m);
  send(s);
}

void Rig::set_targets_um(int16_t um) {
  tilde::proto::SetTargets t;
  for (int16_t& v : t.target_um) {
    v = um;
  }
  send(t);
}

void Rig::fault_clear(uint16_t mask) {
  tilde::proto::FaultClear c;
  c.mask = mask;
  send(c);
}

uint16_t Rig::stats_get() {
  tilde::proto::StatsGet g;
  g.port = static_cast<uint8_t>(tilde::proto::Port::HOST);
  return send(g);
}

Decoded Rig::host(size_t session) const {
  const auto& s = Serial.sessions();
  return decode(session < s.size() ? s[session] : s.back());
}

uint64_t Rig::now_ns() const { return fake::now_ns(); }

double Rig::drive(uint8_t joint) const {
  const tilde::drivers::MotorPort& mp = tilde::board::kMotorMap[joint];
  return pca_[mp.board].motor_drive(mp.port);
}

uint64_t Rig::adc_conversions() const {
  uint64_t n = 0;
  for (const auto& a : ads_) {
    n += a.conversions();
  }
  return n;
}

void Rig::hook(void* ctx, bool after) {
  Rig& r = *static_cast<Rig*>(ctx);
  r.advance_plants(r.now_ns());
  if (after) {
    for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
      r.drive_[j] = r.drive(j);
    }
  }
}

double Rig::wiper(uint8_t chip, uint8_t input, uint64_t t_ns) {
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    const tilde::drivers::AdcChannel& c = tilde::board::kAdcMap[j];
    if (c.chip == chip && c.input == input) {
      plants_[j].advance_to(t_ns - t0_ns_, drive_[j]);
      return plants_[j].wiper_volts();
    }
  }
  return 0.0;  // an unwired input: tied to ground
}

void Rig::advance_plants(uint64_t t_ns) {
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    plants_[j].advance_to(t_ns - t0_ns_, drive_[j]);
  }
}

void Rig::check_limits() {
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    const double x = plants_[j].position_mm();
    const double u = drive(j);
    if ((x > 19.5 && u > 0.0) || (x < 0.5 && u < 0.0)) {
      ++limit_violations_;
    }
  }
}

}  // namespace feather_test

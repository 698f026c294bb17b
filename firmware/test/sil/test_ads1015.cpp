// ADS1015 driver against the register-level model: exact bytes, timing, conversions.
#include <stdint.h>

#include <vector>

#include "check.hpp"
#include "drivers/ads1015.hpp"
#include "models/ads1015_model.hpp"
#include "models/sim_i2c_bus.hpp"

using tilde::drivers::Ads1015;
using tilde::hal::I2cStatus;
using tilde::sim::Ads1015Model;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;

namespace {

using Bytes = std::vector<uint8_t>;

// Answers every read with fixed bytes (for the sign extension).
struct FixedBus : tilde::hal::I2cBus {
  uint8_t answer[2] = {0, 0};
  I2cStatus write(uint8_t, const uint8_t*, size_t) override { return I2cStatus::OK; }
  I2cStatus write_read(uint8_t, const uint8_t*, size_t, uint8_t* r, size_t rn) override {
    for (size_t i = 0; i < rn; ++i) {
      r[i] = answer[i & 1U];
    }
    return I2cStatus::OK;
  }
};

struct Rig {
  SimClock clock;
  SimI2cBus bus{clock};
  double volts[4] = {0.0, 0.0, 0.0, 0.0};
  Ads1015Model model{[this](uint8_t input, uint64_t) { return volts[input]; }};
  Rig() {
    bus.attach(0x48, &model);
    bus.set_logging(true);
  }
  void idle_us(uint32_t us) { clock.advance(static_cast<uint64_t>(us) * 1000U); }
};

}  // namespace

TEST_CASE("ads1015: the config word: OS, AINx vs GND, PGA, single-shot, data rate, comparator off") {
  FixedBus b;
  const Ads1015 fast(b, 0x48);  // FS_4096, 3300 SPS
  // 1 100 001 1 | 110 0 0 0 11
  CHECK_EQ(fast.config_word(0), 0xC3C3);
  CHECK_EQ(fast.config_word(1), 0xD3C3);
  CHECK_EQ(fast.config_word(2), 0xE3C3);
  CHECK_EQ(fast.config_word(3), 0xF3C3);
  const Ads1015 slow(b, 0x49, Ads1015::Pga::FS_6144, Ads1015::Rate::SPS_128);
  CHECK_EQ(slow.config_word(3), 0xF103);  // 1 111 000 1 | 000 0 0 0 11
  const Ads1015 mid(b, 0x4A, Ads1015::Pga::FS_256, Ads1015::Rate::SPS_1600);
  CHECK_EQ(mid.config_word(1), 0xDB83);  // 1 101 101 1 | 100 0 0 0 11
}

TEST_CASE("ads1015: worst-case conversion time = period * 1.1 + 25 us, rounded up") {
  FixedBus b;
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_3300).conversion_us(), 334U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_2400).conversion_us(), 459U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_1600).conversion_us(), 688U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_920).conversion_us(), 1196U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_490).conversion_us(), 2245U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_250).conversion_us(), 4400U + 25U);
  CHECK_EQ(Ads1015(b, 0x48, Ads1015::Pga::FS_4096, Ads1015::Rate::SPS_128).conversion_us(), 8594U + 25U);
}

TEST_CASE("ads1015: read() sign-extends the 12-bit result in bits 15:4") {
  FixedBus b;
  Ads1015 adc(b, 0x48);
  int16_t c = 0;
  const struct {
    uint8_t hi, lo;
    int16_t counts;
  } cases[] = {{0x00, 0x00, 0}, {0x1F, 0x40, 500}, {0x7F, 0xF0, 2047}, {0x7F, 0xFF, 2047},
               {0xFF, 0xF0, -1}, {0x80, 0x00, -2048}, {0xC0, 0x00, -1024}, {0x00, 0x1F, 1}};
  for (const auto& k : cases) {
    b.answer[0] = k.hi;
    b.answer[1] = k.lo;
    REQUIRE(adc.read(c) == I2cStatus::OK);
    CHECK_EQ(c, k.counts);
  }
}

TEST_CASE("ads1015: start(2) is one write [0x01, 0xE3, 0xC3]; read is write_read([0x00]) of 2 bytes") {
  Rig rig;
  rig.volts[2] = 1.0;  // 500 counts of 2 mV
  Ads1015 adc(rig.bus, 0x48);
  REQUIRE(adc.start(2) == I2cStatus::OK);
  REQUIRE_EQ(rig.bus.log().size(), 1U);
  CHECK_EQ(rig.bus.log()[0].addr, 0x48);
  CHECK_FALSE(rig.bus.log()[0].is_read);
  CHECK(rig.bus.log()[0].written == Bytes({0x01, 0xE3, 0xC3}));
  CHECK_EQ(rig.bus.log()[0].t_end_ns - rig.bus.log()[0].t_start_ns, 96300U);

  rig.idle_us(adc.conversion_us());
  int16_t c = 0;
  REQUIRE(adc.read(c) == I2cStatus::OK);
  CHECK_EQ(c, 500);
  REQUIRE_EQ(rig.bus.log().size(), 2U);
  const auto& r = rig.bus.log()[1];
  CHECK(r.is_read);
  CHECK(r.written == Bytes({0x00}));
  CHECK(r.read == Bytes({0x1F, 0x40}));
  CHECK_EQ(r.t_end_ns - r.t_start_ns, 121300U);
  CHECK_EQ(rig.model.stale_reads(), 0U);
  CHECK_EQ(rig.model.conversions(), 1U);
}

TEST_CASE("ads1015: ready() reads OS from the config register: 0 while converting, 1 when done") {
  Rig rig;
  Ads1015 adc(rig.bus, 0x48);
  bool done = false;
  REQUIRE(adc.ready(done) == I2cStatus::OK);
  CHECK(done);  // power-on: idle
  REQUIRE(adc.start(0) == I2cStatus::OK);
  REQUIRE(adc.ready(done) == I2cStatus::OK);
  CHECK_FALSE(done);
  CHECK(rig.bus.log().back().written == Bytes({0x01}));
  CHECK(rig.bus.log().back().read == Bytes({0x43, 0xC3}));  // the config, OS = 0
  rig.idle_us(adc.conversion_us());
  REQUIRE(adc.ready(done) == I2cStatus::OK);
  CHECK(done);
  CHECK(rig.bus.log().back().read == Bytes({0xC3, 0xC3}));
}

TEST_CASE("ads1015 model: reading too early returns the previous result and counts a stale read") {
  Rig rig;
  Ads1015 adc(rig.bus, 0x48);
  rig.volts[0] = 0.5;
  rig.volts[1] = 1.5;
  int16_t c = 0;
  REQUIRE(adc.start(0) == I2cStatus::OK);
  rig.idle_us(adc.conversion_us());
  REQUIRE(adc.read(c) == I2cStatus::OK);
  CHECK_EQ(c, 250);
  REQUIRE(adc.start(1) == I2cStatus::OK);
  REQUIRE(adc.read(c) == I2cStatus::OK);  // at once: the conversion is 328 us long
  CHECK_EQ(c, 250);
  CHECK_EQ(rig.model.stale_reads(), 1U);
  rig.idle_us(adc.conversion_us());
  REQUIRE(adc.read(c) == I2cStatus::OK);
  CHECK_EQ(c, 750);
  CHECK_EQ(rig.model.stale_reads(), 1U);
}

TEST_CASE("ads1015 model: the conversion ends after period * rate_factor + 25 us, sampled at its start") {
  Rig rig;
  std::vector<uint64_t> sampled;
  Ads1015Model m([&](uint8_t, uint64_t t) {
    sampled.push_back(t);
    return 1.0;
  });
  m.set_rate_factor(1.1);
  const uint8_t cfg[3] = {0x01, 0xC3, 0xC3};  // AIN0, 3300 SPS
  REQUIRE(m.on_write(cfg, 3, 1000));
  REQUIRE_EQ(sampled.size(), 1U);
  CHECK_EQ(sampled[0], 1000U);
  const uint64_t end = 1000U + 333333U + 25000U;  // 303030.3 ns * 1.1, rounded
  CHECK_EQ(m.config(end - 1) & 0x8000U, 0U);
  CHECK_EQ(m.conversion(end - 1), 0U);
  CHECK_EQ(m.config(end) & 0x8000U, 0x8000U);
  CHECK_EQ(m.conversion(end), 500U << 4);
  // OS = 1 while a conversion runs does not start another.
  REQUIRE(m.on_write(cfg, 3, end + 10));
  REQUIRE(m.on_write(cfg, 3, end + 20));
  CHECK_EQ(sampled.size(), 2U);
}

TEST_CASE("ads1015 model: PGA scaling, clipping, and the differential and single-ended mux") {
  double v[4] = {0.0, 0.0, 0.0, 0.0};
  Ads1015Model m([&](uint8_t i, uint64_t) { return v[i]; });
  auto convert = [&](uint16_t cfg) {
    const uint8_t w[3] = {0x01, static_cast<uint8_t>(cfg >> 8), static_cast<uint8_t>(cfg & 0xFF)};
    static uint64_t t = 0;
    t += 10000000;
    m.on_write(w, 3, t);
    return static_cast<int16_t>(m.conversion(t + 9000000)) >> 4;
  };
  v[0] = 1.0;
  CHECK_EQ(convert(0xC3C3), 500);   // FS_4096: 2 mV
  CHECK_EQ(convert(0xC5C3), 1000);  // FS_2048: 1 mV
  CHECK_EQ(convert(0xC1C3), 333);   // FS_6144: 3 mV (333.3)
  v[0] = 5.0;
  CHECK_EQ(convert(0xC3C3), 2047);  // clipped at full scale
  v[0] = 1.0;
  v[1] = 1.5;
  CHECK_EQ(convert(0x83C3), -250);  // MUX 000: AIN0 - AIN1
  v[3] = 0.5;
  CHECK_EQ(convert(0xA3C3), 500);   // MUX 010: AIN1 - AIN3
  v[1] = -9.0;
  CHECK_EQ(convert(0x83C3), 2047);
  v[0] = -9.0;
  v[1] = 0.0;
  CHECK_EQ(convert(0x83C3), -2048);
}

TEST_CASE("ads1015 model: pointer register semantics and repeated reads") {
  Ads1015Model m([](uint8_t, uint64_t) { return 0.0; });
  uint8_t r[4] = {0, 0, 0, 0};
  m.on_read(r, 2, 0);  // power-on pointer 0: conversion register
  CHECK_EQ(r[0], 0x00);
  CHECK_EQ(r[1], 0x00);
  const uint8_t p1 = 0x01;
  m.on_write(&p1, 1, 0);
  CHECK_EQ(m.pointer(), 1);
  m.on_read(r, 4, 0);  // the config, twice
  CHECK_EQ(r[0], 0x85);
  CHECK_EQ(r[1], 0x83);
  CHECK_EQ(r[2], 0x85);
  CHECK_EQ(r[3], 0x83);
  const uint8_t hi[3] = {0x03, 0x12, 0x34};
  m.on_write(hi, 3, 0);
  m.on_read(r, 2, 0);
  CHECK_EQ(r[0], 0x12);
  CHECK_EQ(r[1], 0x34);
  const uint8_t conv[3] = {0x00, 0x55, 0x55};  // read-only: ignored
  m.on_write(conv, 3, 0);
  m.on_read(r, 2, 0);
  CHECK_EQ(r[0], 0x00);
  CHECK_EQ(m.conversions(), 0U);
}

TEST_CASE("ads1015 model: continuous mode converts at the data rate, each from its own sample") {
  std::vector<uint64_t> sampled;
  Ads1015Model m([&](uint8_t, uint64_t t) {
    sampled.push_back(t);
    return static_cast<double>(t) * 1e-9;  // 1 V per second
  });
  // 1600 SPS (P = 625 us), FS_4096, AIN0, continuous (MODE = 0).
  const uint8_t w[3] = {0x01, 0x42, 0x83};
  REQUIRE(m.on_write(w, 3, 100000000));  // t = 0.1 s
  CHECK_EQ(m.config(100000000) & 0x8000U, 0U);  // converting
  CHECK_EQ(m.conversion(100000000 + 25000 + 624999), 0U);
  // The first conversion sampled at 0.1 s + 25 us -> 0.100025 V = 50 counts.
  CHECK_EQ(m.conversion(100000000 + 25000 + 625000), 50U << 4);
  CHECK_EQ(m.conversions(), 1U);
  // At 1.1 s, 1599 conversions have ended; the last sampled at 0.100025 s + 1598 * 625 us
  // = 1.098775 s -> 549.4 counts.
  const uint16_t c = m.conversion(1100000000);
  CHECK_EQ(static_cast<int16_t>(c) >> 4, 549);
  CHECK_EQ(m.conversions(), (1100000000U - 100000000U - 25000U) / 625000U);
  CHECK_EQ(sampled.back(), 100000000U + 25000U + (m.conversions() - 1U) * 625000U);
}

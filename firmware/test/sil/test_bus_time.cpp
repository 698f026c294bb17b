// Bus-time model (drivers/bus_time) and the simulated bus that charges it (SimI2cBus).
#include <stdint.h>

#include <vector>

#include "check.hpp"
#include "deltahand/deltahand_config.hpp"
#include "drivers/bus_time.hpp"
#include "drivers/motor_bank.hpp"
#include "models/sim_i2c_bus.hpp"

using tilde::drivers::BusTiming;
using tilde::drivers::write_ns;
using tilde::drivers::write_read_ns;
using tilde::hal::I2cStatus;
using tilde::sim::I2cDevice;
using tilde::sim::SimClock;
using tilde::sim::SimI2cBus;

namespace {

// Records what the bus hands it, with the time stamps; answers reads with a counter.
struct Probe : I2cDevice {
  std::vector<uint64_t> write_t;
  std::vector<std::vector<uint8_t>> writes;
  std::vector<uint64_t> read_t;
  bool nack = false;
  uint8_t next = 0xA0;
  bool on_write(const uint8_t* data, size_t n, uint64_t t_ns) override {
    write_t.push_back(t_ns);
    writes.emplace_back(data, data + n);
    return !nack;
  }
  void on_read(uint8_t* data, size_t n, uint64_t t_ns) override {
    read_t.push_back(t_ns);
    for (size_t i = 0; i < n; ++i) {
      data[i] = next++;
    }
  }
};

}  // namespace

TEST_CASE("bus_time: fast mode (400 kHz): 2.5 us per bit, 9 bits a byte, START/STOP one bit, tBUF 1.3 us") {
  const BusTiming t;  // 400 kHz, tBUF 1300 ns, no gap
  // ADS1015 start: address + pointer + config word = 4 bytes: 1 + 36 + 1 = 38 bits.
  CHECK_EQ(write_ns(t, 3), 38U * 2500U + 1300U);
  CHECK_EQ(write_ns(t, 3), 96300U);
  // Address only (a NACKed address costs this much).
  CHECK_EQ(write_ns(t, 0), 11U * 2500U + 1300U);
  // ADS1015 read: START, addr, pointer, Sr, addr, 2 bytes, STOP = 3 + 5 * 9 = 48 bits.
  CHECK_EQ(write_read_ns(t, 1, 2), 120000U + 1300U);
  // Plain read (no write phase, no repeated START): START, addr, 2 bytes, STOP = 29 bits.
  CHECK_EQ(write_read_ns(t, 0, 2), 29U * 2500U + 1300U);
  // PCA9685 run of 30 LED bytes: address + register + 30 = 32 bytes.
  CHECK_EQ(write_ns(t, 31), (2U + 32U * 9U) * 2500U + 1300U);
}

TEST_CASE("bus_time: other clocks, the master's gap, rounding up once per transaction, saturation") {
  BusTiming std_mode;
  std_mode.clock_hz = 100000;
  std_mode.tbuf_ns = 4700;
  CHECK_EQ(write_ns(std_mode, 3), 38U * 10000U + 4700U);
  CHECK_EQ(write_read_ns(std_mode, 1, 2), 48U * 10000U + 4700U);

  BusTiming fm_plus;
  fm_plus.clock_hz = 1000000;
  fm_plus.tbuf_ns = 500;
  fm_plus.gap_ns = 2000;
  CHECK_EQ(write_ns(fm_plus, 3), 38000U + 500U + 2000U);

  // 3.4 MHz: 294.117... ns a bit; 38 bits = 11176.47 ns, rounded up once (not per bit:
  // that would give 38 * 295 = 11210).
  BusTiming hs;
  hs.clock_hz = 3400000;
  hs.tbuf_ns = 0;
  CHECK_EQ(write_ns(hs, 3), 11177U);

  // A huge transfer saturates instead of wrapping.
  const BusTiming t;
  CHECK_EQ(write_ns(t, 10000000U), 0xFFFFFFFFU);
}

TEST_CASE("sim bus: a write is charged write_ns, stamped at its STOP, logged byte for byte") {
  SimClock clock;
  clock.set(1000000);
  SimI2cBus bus(clock);
  Probe p;
  bus.attach(0x40, &p);
  bus.set_logging(true);
  const uint8_t data[3] = {0x01, 0x02, 0x03};
  REQUIRE(bus.write(0x40, data, 3) == I2cStatus::OK);
  CHECK_EQ(clock.now_ns(), 1000000U + 96300U);
  REQUIRE_EQ(p.write_t.size(), 1U);
  CHECK_EQ(p.write_t[0], 1000000U + 95000U);  // STOP, before tBUF
  CHECK(p.writes[0] == std::vector<uint8_t>({0x01, 0x02, 0x03}));
  REQUIRE_EQ(bus.log().size(), 1U);
  const auto& r = bus.log()[0];
  CHECK_EQ(r.t_start_ns, 1000000U);
  CHECK_EQ(r.t_end_ns, 1000000U + 96300U);
  CHECK_EQ(r.addr, 0x40);
  CHECK(r.written == std::vector<uint8_t>({0x01, 0x02, 0x03}));
  CHECK(r.read.empty());
  CHECK_FALSE(r.is_read);
  CHECK(r.status == I2cStatus::OK);
  CHECK_EQ(bus.busy_ns(), 96300U);
  CHECK_EQ(bus.transactions(), 1U);
  CHECK_EQ(bus.bytes(), 4U);
}

TEST_CASE("sim bus: write_read stamps the write phase at its end and the read at the STOP") {
  SimClock clock;
  SimI2cBus bus(clock);
  Probe p;
  bus.attach(0x48, &p);
  bus.set_logging(true);
  const uint8_t ptr = 0x00;
  uint8_t r[2] = {0, 0};
  REQUIRE(bus.write_read(0x48, &ptr, 1, r, 2) == I2cStatus::OK);
  REQUIRE_EQ(p.write_t.size(), 1U);
  REQUIRE_EQ(p.read_t.size(), 1U);
  CHECK_EQ(p.write_t[0], 19U * 2500U);  // START + address + pointer
  CHECK_EQ(p.read_t[0], 48U * 2500U);   // ... + Sr + address + 2 bytes + STOP
  CHECK_EQ(clock.now_ns(), 121300U);
  CHECK_EQ(r[0], 0xA0);
  CHECK_EQ(r[1], 0xA1);
  REQUIRE_EQ(bus.log().size(), 1U);
  CHECK(bus.log()[0].is_read);
  CHECK(bus.log()[0].written == std::vector<uint8_t>({0x00}));
  CHECK(bus.log()[0].read == std::vector<uint8_t>({0xA0, 0xA1}));
  CHECK_EQ(bus.bytes(), 5U);

  // A plain read: no on_write at all.
  REQUIRE(bus.write_read(0x48, nullptr, 0, r, 2) == I2cStatus::OK);
  CHECK_EQ(p.write_t.size(), 1U);
  CHECK_EQ(p.read_t.size(), 2U);
  CHECK_EQ(p.read_t[1], 121300U + 29U * 2500U);
  CHECK_EQ(clock.now_ns(), 121300U + 73800U);
  CHECK_EQ(bus.bytes(), 8U);
}

TEST_CASE("sim bus: absent and unplugged devices NACK the address; a refusing device NACKs data") {
  SimClock clock;
  SimI2cBus bus(clock);
  Probe p;
  bus.attach(0x60, &p);
  const uint8_t d[2] = {0x00, 0x20};
  CHECK(bus.write(0x61, d, 2) == I2cStatus::NACK_ADDR);  // nobody there
  CHECK_EQ(clock.now_ns(), 28800U);                       // START, address, STOP, tBUF
  bus.set_present(0x60, false);
  uint8_t r[2] = {0, 0};
  CHECK(bus.write_read(0x60, d, 1, r, 2) == I2cStatus::NACK_ADDR);
  CHECK_EQ(r[0], 0xFF);
  CHECK_EQ(r[1], 0xFF);
  CHECK_EQ(clock.now_ns(), 2U * 28800U);
  CHECK(p.write_t.empty());
  CHECK(p.read_t.empty());
  bus.set_present(0x60, true);
  CHECK(bus.write(0x60, d, 2) == I2cStatus::OK);
  p.nack = true;
  CHECK(bus.write(0x60, d, 2) == I2cStatus::NACK_DATA);
  CHECK_EQ(bus.transactions(), 4U);
  CHECK_EQ(bus.busy_ns(), clock.now_ns());
}

TEST_CASE("bus budget: a cycle is the 12 joints' traffic plus a share of the motor wings' MODE1 check") {
  // Per joint an ADC read (1 + 2), a conversion start (3) and a PWM write (3); the
  // health check reads one MODE1 (1 + 1) every MotorBank::kCheckSteps cycles.
  BusTiming t;
  const uint32_t joints_ns = 12U * (write_read_ns(t, 1, 2) + write_ns(t, 3) + write_ns(t, 3));
  const uint32_t check_ns = write_read_ns(t, 1, 1) / tilde::drivers::MotorBank::kCheckSteps;
  CHECK_EQ(check_ns, 98800U / 4U);
  CHECK_EQ(tilde::deltahand::cycle_bus_us(400), (joints_ns + check_ns + 999U) / 1000U);
  CHECK_EQ(tilde::deltahand::cycle_bus_us(400), 3792U);
  // With 200 us of CPU: 250 Hz still fits a 4 ms period at 400 kHz, 251 Hz no longer.
  tilde::deltahand::Config c;
  tilde::deltahand::config_defaults(c);
  uint16_t detail = 0;
  CHECK(tilde::deltahand::config_set(c, tilde::proto::param::kControlHz, 0, 251, detail) ==
        tilde::proto::Error::OUT_OF_RANGE);
  CHECK_EQ(detail, tilde::proto::param::kI2cKhz);
  CHECK(tilde::deltahand::config_set(c, tilde::proto::param::kControlHz, 0, 250, detail) == tilde::proto::Error::NONE);
}

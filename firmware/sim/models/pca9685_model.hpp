// Register-level model of the NXP PCA9685 (MODE1/MODE2, 16 LED channels, ALL_LED,
// PRE_SCALE; auto-increment per MODE1.AI, PRE_SCALE writable only while asleep),
// and of the TB6612 H-bridges an Adafruit motor wing drives from it. The wing's supply
// can be switched: off, nothing answers and the bridges are dead; on again, the chip
// is in its power-on reset state.
#pragma once

#include <stdint.h>

#include "models/i2c_device.hpp"

namespace tilde {
namespace sim {

class Pca9685Model : public I2cDevice {
 public:
  Pca9685Model();

  bool on_write(const uint8_t* data, size_t n, uint64_t t_ns) override;
  void on_read(uint8_t* data, size_t n, uint64_t t_ns) override;
  bool answers() const override { return powered_; }

  // Off: the address is NACKed and every output is dead. On (from off): every register
  // to its power-on value (MODE1 0x11: SLEEP, ALLCALL, auto-increment off; every LED
  // full off; PRE_SCALE 0x1E). Counters are kept.
  void set_powered(bool on);
  bool powered() const { return powered_; }

  uint8_t reg(uint8_t addr) const { return regs_[addr]; }
  // Channel output as a duty in 0..4096 (full-on / full-off bits applied; ALL_LED
  // included; 0 while asleep or unpowered).
  uint16_t duty(uint8_t channel) const;
  bool asleep() const;
  // Writes received (transactions with at least one data byte), for tests.
  uint64_t writes() const { return writes_; }

  // The TB6612 bridge on motor port 1..4 of an Adafruit wing: signed drive in
  // -1..1 (PWM duty, sign from IN1/IN2), 0 when coasting or braking.
  double motor_drive(uint8_t port) const;
  // True when both inputs are high (short brake).
  bool motor_brake(uint8_t port) const;

 private:
  void power_on_reset();

  uint8_t regs_[256];
  uint8_t pointer_ = 0;
  uint64_t writes_ = 0;
  bool powered_ = true;
};

}  // namespace sim
}  // namespace tilde

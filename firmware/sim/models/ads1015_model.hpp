// Register-level model of the TI ADS1015: pointer, config and conversion registers,
// single-shot and continuous modes, the mux, PGA and data rate. A conversion starts
// when a config write sets OS (single-shot) and takes one sample period at the data
// rate (times `rate_factor`, for a chip that runs slow) plus 25 us wake-up; until it
// ends, OS reads 0 and the conversion register keeps the previous result. The input
// is sampled at the start, from the source callback.
#pragma once

#include <stdint.h>

#include <functional>

#include "models/i2c_device.hpp"

namespace tilde {
namespace sim {

class Ads1015Model : public I2cDevice {
 public:
  // Volts on AIN`input` (0..3) at time t.
  using Source = std::function<double(uint8_t input, uint64_t t_ns)>;

  explicit Ads1015Model(Source source);

  bool on_write(const uint8_t* data, size_t n, uint64_t t_ns) override;
  void on_read(uint8_t* data, size_t n, uint64_t t_ns) override;

  void set_rate_factor(double f) { rate_factor_ = f; }
  // Registers as the chip holds them at time t (conversions finish lazily).
  uint16_t config(uint64_t t_ns);
  uint16_t conversion(uint64_t t_ns);
  uint8_t pointer() const { return pointer_; }
  // Conversions completed (counted when the model next looks at the time: any access).
  uint64_t conversions() const { return conversions_; }
  // Reads of the conversion register while a single-shot conversion was in progress,
  // i.e. reads that got the previous result. A correct driver never makes one.
  uint64_t stale_reads() const { return stale_reads_; }

 private:
  void settle(uint64_t t_ns);
  int16_t convert(uint8_t mux, uint64_t t_ns) const;
  uint64_t conversion_ns() const;

  Source source_;
  double rate_factor_ = 1.0;
  uint8_t pointer_ = 0;
  uint16_t config_ = 0x8583;  // power-on default
  uint16_t conversion_ = 0;
  bool busy_ = false;
  uint64_t done_at_ns_ = 0;
  int16_t pending_ = 0;
  uint64_t conversions_ = 0;
  uint64_t stale_reads_ = 0;
  uint16_t lo_thresh_ = 0x8000;  // power-on defaults
  uint16_t hi_thresh_ = 0x7FFF;
  // Continuous mode: conversion k (0, 1, ...) samples at cont_start_ns_ + 25 us + k * P
  // and ends one period P later; cont_done_ of them have been taken into account.
  bool continuous_ = false;
  uint64_t cont_start_ns_ = 0;
  uint64_t cont_done_ = 0;
  uint64_t period_ns() const;
};

}  // namespace sim
}  // namespace tilde

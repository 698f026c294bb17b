// The simulated I2C bus: routes each transaction to the device at its address,
// advances the SimClock by the transaction's bus time (drivers/bus_time.hpp), and
// keeps a log of the exact bytes for tests. Faults can be injected per address.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <string>
#include <vector>

#include "drivers/bus_time.hpp"
#include "hal/i2c_bus.hpp"
#include "models/i2c_device.hpp"
#include "models/sim_clock.hpp"

namespace tilde {
namespace sim {

struct I2cRecord {
  uint64_t t_start_ns;
  uint64_t t_end_ns;
  uint8_t addr;
  std::vector<uint8_t> written;  // data bytes after the address (the register pointer first)
  std::vector<uint8_t> read;     // bytes read back (empty for a plain write)
  bool is_read;                  // write_read()
  hal::I2cStatus status;
};

class SimI2cBus : public hal::I2cBus {
 public:
  SimI2cBus(SimClock& clock, drivers::BusTiming timing = drivers::BusTiming());

  void attach(uint8_t addr, I2cDevice* dev);
  // A device that is not present (unplugged), or does not answer (I2cDevice::answers(),
  // unpowered), NACKs its address.
  void set_present(uint8_t addr, bool present);
  void set_timing(const drivers::BusTiming& t) { timing_ = t; }
  const drivers::BusTiming& timing() const { return timing_; }

  // Devices see on_write() stamped at the end of the write phase (the STOP for a plain
  // write) and on_read() at the STOP; the clock ends the call advanced by write_ns() or
  // write_read_ns(). An address nobody answers: NACK_ADDR, charged write_ns(t, 0).
  hal::I2cStatus write(uint8_t addr, const uint8_t* data, size_t n) override;
  hal::I2cStatus write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) override;

  // Logging is off by default (the virtual board runs for hours).
  void set_logging(bool on) { logging_ = on; }
  const std::vector<I2cRecord>& log() const { return log_; }
  void clear_log() { log_.clear(); }
  // Totals since construction.
  uint64_t busy_ns() const { return busy_ns_; }
  uint64_t transactions() const { return transactions_; }
  uint64_t bytes() const { return bytes_; }  // address bytes included

 private:
  struct Slot {
    uint8_t addr;
    I2cDevice* dev;
    bool present;
  };
  Slot* find(uint8_t addr);
  static bool answering(const Slot* s);
  // Advances the clock by the transaction's bus time, counts it, and logs it.
  void finish(uint64_t t0, uint64_t dur, uint8_t addr, hal::I2cStatus st, const uint8_t* w, size_t wn,
              const uint8_t* r, size_t rn, bool is_read);

  SimClock& clock_;
  drivers::BusTiming timing_;
  std::vector<Slot> slots_;
  bool logging_ = false;
  std::vector<I2cRecord> log_;
  uint64_t busy_ns_ = 0;
  uint64_t transactions_ = 0;
  uint64_t bytes_ = 0;
};

}  // namespace sim
}  // namespace tilde

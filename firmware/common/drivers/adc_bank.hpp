// Reads the hand's 12 potentiometers from three ADS1015s, the chips converting in
// parallel. A cycle starts one conversion on every chip; each chip is read once its
// worst-case conversion time has passed, and its next channel is started right
// after the read. step() does at most one bus transaction, so the main loop serves
// the serial ports in between and no call ever waits on a conversion.
//
// A chip that fails a transaction gets no more traffic this cycle: its joints are
// invalid for the cycle and its failure count goes up (the supervisor turns a run of
// failed cycles into ADC_TIMEOUT). A successful cycle resets the count.
#pragma once

#include <stdint.h>

#include "drivers/ads1015.hpp"
#include "hal/i2c_bus.hpp"

namespace tilde {
namespace drivers {

constexpr uint8_t kAdcChips = 3;
constexpr uint8_t kAdcJoints = 12;

// Where joint j is wired: chip index (0..2, into the address list) and input (0..3).
struct AdcChannel {
  uint8_t chip;
  uint8_t input;
};

class AdcBank {
 public:
  enum class Step : uint8_t {
    IDLE = 0,         // no cycle running (never started, or finished)
    WAITING = 1,      // conversions in flight, none ready yet: nothing to do now
    TRANSACTION = 2,  // one transaction was made
  };

  AdcBank(hal::I2cBus& bus, const uint8_t (&addr)[kAdcChips], const AdcChannel (&map)[kAdcJoints]);

  // Begins a cycle at now_us (the previous one's results stay readable until it ends).
  // A cycle abandoned before its end: its results are dropped, and a conversion it left
  // running is waited out before that chip is started again.
  void start_cycle(uint32_t now_us);
  // A conversion is timed from the now_us of the step() after the one that started it
  // (surely after the start transaction ended): read once conversion_us() has passed.
  Step step(uint32_t now_us);
  // True from the end of a cycle until the next start_cycle().
  bool done() const;

  // The last finished cycle's results, by joint.
  int16_t counts(uint8_t joint) const { return counts_[joint]; }
  bool valid(uint8_t joint) const { return (valid_ & (1U << joint)) != 0U; }
  uint16_t valid_mask() const { return valid_; }
  // Consecutive cycles in which the chip failed a transaction.
  uint8_t chip_failures(uint8_t chip) const { return failures_[chip]; }
  hal::I2cStatus last_error(uint8_t chip) const { return last_error_[chip]; }
  // Transactions made in the last finished cycle (for the bus budget).
  uint8_t transactions() const { return last_transactions_; }

  Ads1015& chip(uint8_t i) { return chips_[i]; }

 private:
  struct ChipState {
    uint8_t queue[kAdcJoints];  // joints this chip serves, in order
    uint8_t n;                  // how many
    uint8_t next;               // index of the next joint to start
    uint8_t converting;         // joint in flight, 0xFF if none
    uint32_t ready_at_us;       // when the conversion in flight is surely done
    bool stamp_due;             // started; ready_at_us is set at the next step() (see .cpp)
    bool failed;                // failed this cycle: skipped until the next
  };

  void finish_cycle();

  Ads1015 chips_[kAdcChips];
  ChipState state_[kAdcChips];
  uint8_t input_[kAdcJoints];  // joint -> ADS1015 input (0..3), from the map
  int16_t counts_[kAdcJoints] = {};
  int16_t pending_counts_[kAdcJoints] = {};
  uint16_t valid_ = 0;
  uint16_t pending_valid_ = 0;
  uint8_t failures_[kAdcChips] = {};
  hal::I2cStatus last_error_[kAdcChips] = {};
  bool running_ = false;
  uint8_t transactions_ = 0;
  uint8_t last_transactions_ = 0;
};

}  // namespace drivers
}  // namespace tilde

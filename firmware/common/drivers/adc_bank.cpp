#include "drivers/adc_bank.hpp"

// The schedule, one transaction per step():
//   1. A chip with no conversion in flight and joints left is started first: at the
//      beginning of a cycle every chip (in index order), and after each read the chip
//      just read, so its next conversion overlaps the other chips' traffic.
//   2. Otherwise the chip whose conversion is surely done is read; among several, the
//      one that became ready first.
//   3. Otherwise WAITING (conversions in flight, none done).
//
// When a conversion counts from: step() only knows the time its caller passes in,
// which is from before the transaction it makes, and a start costs about 0.1 ms of
// bus time at 400 kHz (0.4 ms at 100 kHz) before the chip begins converting. So the
// conversion is timed from the now_us of the NEXT step() call, which is surely after
// start() returned: ready_at_us = (that now_us) + conversion_us(). In a main loop that
// calls step() back to back this is the end of the start transaction to within the
// loop's own latency; a slower loop only reads later, never early. No bus-speed
// constant is needed.
//
// Times are compared wrap-safe (int32_t(now - t) >= 0), so micros() may wrap.

namespace tilde {
namespace drivers {
namespace {

constexpr uint8_t kNone = 0xFF;
// A conversion left running by a cycle that start_cycle() abandoned: the chip ignores a
// new start until it ends (OS = 1 during a conversion does nothing), so it is waited out.
constexpr uint8_t kAbandoned = 0xFE;

bool reached(uint32_t now, uint32_t t) { return static_cast<int32_t>(now - t) >= 0; }
bool before(uint32_t a, uint32_t b) { return static_cast<int32_t>(a - b) < 0; }

}  // namespace

AdcBank::AdcBank(hal::I2cBus& bus, const uint8_t (&addr)[kAdcChips], const AdcChannel (&map)[kAdcJoints])
    : chips_{Ads1015(bus, addr[0]), Ads1015(bus, addr[1]), Ads1015(bus, addr[2])}, state_{}, input_{} {
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    ChipState& s = state_[c];
    s.n = 0;
    s.next = 0;
    s.converting = kNone;
    s.ready_at_us = 0;
    s.stamp_due = false;
    s.failed = false;
  }
  // Each chip's queue: its joints in joint order. A joint wired to a chip index out of
  // range is never read (always invalid).
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    input_[j] = static_cast<uint8_t>(map[j].input & 0x03U);
    if (map[j].chip < kAdcChips) {
      ChipState& s = state_[map[j].chip];
      s.queue[s.n] = j;
      ++s.n;
    }
  }
}

void AdcBank::start_cycle(uint32_t now_us) {
  (void)now_us;  // every start is timed from the step() after it (see the top of the file)
  // A cycle still running is abandoned: its partial results are dropped, and a chip
  // still converting is first waited out (its timing is kept).
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    ChipState& s = state_[c];
    s.next = 0;
    s.converting = (running_ && !s.failed && s.converting != kNone) ? kAbandoned : kNone;
    s.failed = false;
  }
  pending_valid_ = 0;
  transactions_ = 0;
  running_ = true;
}

bool AdcBank::done() const { return !running_; }

void AdcBank::finish_cycle() {
  for (uint8_t j = 0; j < kAdcJoints; ++j) {
    if ((pending_valid_ & (1U << j)) != 0U) {
      counts_[j] = pending_counts_[j];  // an invalid joint keeps its last valid reading
    }
  }
  valid_ = pending_valid_;
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    if (state_[c].failed) {
      if (failures_[c] < 0xFFU) {
        ++failures_[c];
      }
    } else {
      failures_[c] = 0;
    }
  }
  last_transactions_ = transactions_;
  running_ = false;
}

AdcBank::Step AdcBank::step(uint32_t now_us) {
  if (!running_) {
    return Step::IDLE;
  }
  // Conversions started by the previous call are timed from now.
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    ChipState& s = state_[c];
    if (s.stamp_due) {
      s.ready_at_us = now_us + chips_[c].conversion_us();
      s.stamp_due = false;
    }
    if (s.converting == kAbandoned && reached(now_us, s.ready_at_us)) {
      s.converting = kNone;  // the abandoned conversion is over: the chip may start again
    }
  }

  // 1. Start a conversion; 2. else read the chip that became ready first.
  uint8_t start = kNone;
  uint8_t read = kNone;
  bool all_done = true;
  for (uint8_t c = 0; c < kAdcChips; ++c) {
    const ChipState& s = state_[c];
    if (s.failed) {
      continue;
    }
    if (s.converting == kNone) {
      if (s.next < s.n) {
        all_done = false;
        if (start == kNone) {
          start = c;
        }
      }
      continue;
    }
    all_done = false;
    if (s.converting == kAbandoned) {
      continue;
    }
    if (reached(now_us, s.ready_at_us) && (read == kNone || before(s.ready_at_us, state_[read].ready_at_us))) {
      read = c;
    }
  }

  if (start == kNone && read == kNone) {
    if (all_done) {
      finish_cycle();  // only when there was nothing at all to do (no joints mapped)
      return Step::IDLE;
    }
    return Step::WAITING;
  }

  const uint8_t c = start != kNone ? start : read;
  ChipState& s = state_[c];
  hal::I2cStatus st;
  if (start != kNone) {
    const uint8_t joint = s.queue[s.next];
    st = chips_[c].start(input_[joint]);
    if (st == hal::I2cStatus::OK) {
      s.converting = joint;
      ++s.next;
      s.stamp_due = true;
    }
  } else {
    const uint8_t joint = s.converting;
    int16_t v = 0;
    st = chips_[c].read(v);
    if (st == hal::I2cStatus::OK) {
      pending_counts_[joint] = v;
      pending_valid_ = static_cast<uint16_t>(pending_valid_ | (1U << joint));
      s.converting = kNone;
    }
  }
  if (transactions_ < 0xFFU) {
    ++transactions_;
  }
  if (st != hal::I2cStatus::OK) {
    // No more traffic to this chip this cycle; none of its joints is valid.
    s.failed = true;
    s.converting = kNone;
    s.stamp_due = false;
    last_error_[c] = st;
    for (uint8_t k = 0; k < s.n; ++k) {
      pending_valid_ = static_cast<uint16_t>(pending_valid_ & ~(1U << s.queue[k]));
    }
  }

  // The cycle ends with its last transaction.
  bool finished = true;
  for (uint8_t k = 0; k < kAdcChips; ++k) {
    const ChipState& o = state_[k];
    if (!o.failed && (o.converting != kNone || o.next < o.n)) {
      finished = false;
      break;
    }
  }
  if (finished) {
    finish_cycle();
  }
  return Step::TRANSACTION;
}

}  // namespace drivers
}  // namespace tilde

// Simulated time for the host-side models, in nanoseconds. Everything in the virtual
// DeltaHand reads this one clock; the bus model advances it by each transaction's
// bus time, and the harness advances it while the firmware idles.
#pragma once

#include <stdint.h>

namespace tilde {
namespace sim {

class SimClock {
 public:
  uint64_t now_ns() const { return now_ns_; }
  uint32_t now_us() const { return static_cast<uint32_t>(now_ns_ / 1000U); }  // wraps like micros()
  void advance(uint64_t ns) { now_ns_ += ns; }
  void set(uint64_t ns) { now_ns_ = ns; }

 private:
  uint64_t now_ns_ = 0;
};

}  // namespace sim
}  // namespace tilde

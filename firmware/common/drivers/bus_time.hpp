// Bus-time model of an I2C master: what a transaction costs on the wire. The virtual
// DeltaHand charges it to its clock, and the schedule budget is computed from it.
//
// A byte is 9 bit-times (8 data + ACK). START, repeated START and STOP are one
// bit-time each, and the bus stays free for tBUF (1.3 us in fast mode) between a
// STOP and the next START. `gap_ns` adds the master's own time per transaction
// (0 for an interrupt-driven controller that chains transactions back to back).
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace tilde {
namespace drivers {

struct BusTiming {
  uint32_t clock_hz = 400000;
  uint32_t tbuf_ns = 1300;
  uint32_t gap_ns = 0;
};

// START, address + n data bytes, STOP, tBUF.
uint32_t write_ns(const BusTiming& t, size_t n);
// START, address + wn bytes, repeated START, address + rn bytes, STOP, tBUF
// (a plain read when wn == 0: no write phase, no repeated START).
uint32_t write_read_ns(const BusTiming& t, size_t wn, size_t rn);

}  // namespace drivers
}  // namespace tilde

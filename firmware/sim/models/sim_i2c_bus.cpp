#include "models/sim_i2c_bus.hpp"

#include <utility>

// Timing of one transaction that starts at t0 (the clock when the call is made):
//   write:      the device's on_write() is stamped at the STOP (t0 + wire time); the
//               clock then advances by drivers::write_ns() (wire time + tBUF + gap).
//   write_read: on_write() is stamped at the end of the write phase (START, address,
//               wn bytes), on_read() at the STOP; the clock advances by
//               drivers::write_read_ns(). With wn == 0 there is no on_write() call.
//   no device answering (absent, set_present(false) or !answers()): NACK_ADDR after the address
//               byte: the clock advances by write_ns(t, 0) (START, address, STOP,
//               tBUF, gap), nothing reaches a device, read bytes are 0xFF.
//   a device refusing a write (on_write() false): NACK_DATA, charged as if all bytes
//               were sent (a master stops at the NACK; the difference is ignored).
// busy_ns() sums the charged times, bytes() counts address bytes and data bytes.

namespace tilde {
namespace sim {
namespace {

// Wire time of `bits` bit-times, as drivers::bus_time rounds it (up to the ns).
uint64_t bits_ns(const drivers::BusTiming& t, uint64_t bits) {
  const uint64_t hz = t.clock_hz == 0U ? 1U : t.clock_hz;
  return (bits * 1000000000ULL + hz - 1U) / hz;
}

}  // namespace

SimI2cBus::SimI2cBus(SimClock& clock, drivers::BusTiming timing) : clock_(clock), timing_(timing) {}

void SimI2cBus::attach(uint8_t addr, I2cDevice* dev) {
  Slot* s = find(addr);
  if (s != nullptr) {
    s->dev = dev;
    s->present = true;
    return;
  }
  slots_.push_back(Slot{addr, dev, true});
}

void SimI2cBus::set_present(uint8_t addr, bool present) {
  Slot* s = find(addr);
  if (s != nullptr) {
    s->present = present;
  }
}

bool SimI2cBus::answering(const Slot* s) {
  return s != nullptr && s->present && s->dev != nullptr && s->dev->answers();
}

SimI2cBus::Slot* SimI2cBus::find(uint8_t addr) {
  for (Slot& s : slots_) {
    if (s.addr == addr) {
      return &s;
    }
  }
  return nullptr;
}

hal::I2cStatus SimI2cBus::write(uint8_t addr, const uint8_t* data, size_t n) {
  const uint64_t t0 = clock_.now_ns();
  Slot* s = find(addr);
  hal::I2cStatus st = hal::I2cStatus::OK;
  uint64_t dur = 0;
  if (!answering(s)) {
    st = hal::I2cStatus::NACK_ADDR;
    dur = drivers::write_ns(timing_, 0);
    bytes_ += 1;
  } else {
    dur = drivers::write_ns(timing_, n);
    const uint64_t stop = t0 + bits_ns(timing_, 1U + 9U * (1U + n) + 1U);
    if (!s->dev->on_write(data, n, stop)) {
      st = hal::I2cStatus::NACK_DATA;
    }
    bytes_ += 1U + n;
  }
  finish(t0, dur, addr, st, data, n, nullptr, 0, false);
  return st;
}

void SimI2cBus::finish(uint64_t t0, uint64_t dur, uint8_t addr, hal::I2cStatus st, const uint8_t* w, size_t wn,
                       const uint8_t* r, size_t rn, bool is_read) {
  clock_.advance(dur);
  busy_ns_ += dur;
  ++transactions_;
  if (logging_) {
    I2cRecord rec;
    rec.t_start_ns = t0;
    rec.t_end_ns = t0 + dur;
    rec.addr = addr;
    rec.written.assign(w, w + wn);
    rec.read.assign(r, r + rn);
    rec.is_read = is_read;
    rec.status = st;
    log_.push_back(std::move(rec));
  }
}

hal::I2cStatus SimI2cBus::write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) {
  const uint64_t t0 = clock_.now_ns();
  Slot* s = find(addr);
  hal::I2cStatus st = hal::I2cStatus::OK;
  uint64_t dur = 0;
  if (!answering(s)) {
    st = hal::I2cStatus::NACK_ADDR;
    dur = drivers::write_ns(timing_, 0);
    for (size_t i = 0; i < rn; ++i) {
      r[i] = 0xFF;  // the pull-ups
    }
    bytes_ += 1;
  } else {
    dur = drivers::write_read_ns(timing_, wn, rn);
    if (wn > 0U) {
      const uint64_t write_end = t0 + bits_ns(timing_, 1U + 9U * (1U + wn));
      if (!s->dev->on_write(w, wn, write_end)) {
        st = hal::I2cStatus::NACK_DATA;
      }
      bytes_ += 1U + wn;
    }
    if (st == hal::I2cStatus::OK) {
      const uint64_t stop = t0 + bits_ns(timing_, (wn > 0U ? 1U + 9U * (1U + wn) : 0U) + 1U + 9U * (1U + rn) + 1U);
      s->dev->on_read(r, rn, stop);
      bytes_ += 1U + rn;
    } else {
      for (size_t i = 0; i < rn; ++i) {
        r[i] = 0xFF;
      }
    }
  }
  finish(t0, dur, addr, st, w, wn, r, rn, true);
  return st;
}

}  // namespace sim
}  // namespace tilde

// The fake Wire library (see Wire.h for what it models of the SAMD core 1.7.16).
#include <Arduino.h>
#include <Wire.h>

TwoWire Wire;

namespace {

constexpr size_t kTxBuffer = 255;  // RingBufferN<256>: isFull() at N - 1

// START + address + n bytes, no STOP: the write phase before a repeated START.
uint64_t open_write_ns(const tilde::drivers::BusTiming& t, size_t n) {
  const uint64_t bits = 1U + 9U * (1U + static_cast<uint64_t>(n));
  return (bits * 1000000000ULL + t.clock_hz - 1U) / t.clock_hz;
}

}  // namespace

void TwoWire::setClock(uint32_t hz) { timing_.clock_hz = hz != 0U ? hz : 1U; }

void TwoWire::beginTransmission(uint8_t addr) {
  tx_addr_ = addr;
  tx_.clear();
  transmission_begun_ = true;
}

size_t TwoWire::write(uint8_t b) {
  if (!transmission_begun_ || tx_.size() >= kTxBuffer) {
    return 0;
  }
  tx_.push_back(b);
  return 1;
}

size_t TwoWire::write(const uint8_t* data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (write(data[i]) == 0U) {
      return i;
    }
  }
  return n;
}

void TwoWire::set_fault(uint8_t addr, const Fault& f, uint32_t calls) { faults_[addr] = Active{f, calls}; }

const TwoWire::Fault* TwoWire::fault(uint8_t addr) {
  auto it = faults_.find(addr);
  if (it == faults_.end()) {
    return nullptr;
  }
  if (it->second.left == 1U) {
    static Fault last;  // this call's, once the entry is gone
    last = it->second.f;
    faults_.erase(it);
    return &last;
  }
  if (it->second.left > 1U) {
    --it->second.left;
  }
  return &it->second.f;
}

uint8_t TwoWire::endTransmission(bool stop) {
  transmission_begun_ = false;
  open_ = false;
  call_hook(false);
  ++transactions_;
  const Fault* f = fault(tx_addr_);
  const uint64_t hold = f != nullptr ? f->hold_ns : 0U;
  auto dev = devices_.find(tx_addr_);
  uint8_t code = 0;
  uint64_t cost = 0;
  if (f != nullptr && f->end_code > 0) {
    code = static_cast<uint8_t>(f->end_code);
    cost = tilde::drivers::write_ns(timing_, 0);
  } else if (dev == devices_.end()) {
    code = 2;  // nobody ACKs the address
    cost = tilde::drivers::write_ns(timing_, 0);
  } else {
    const uint64_t phase = open_write_ns(timing_, tx_.size());
    cost = stop ? tilde::drivers::write_ns(timing_, tx_.size()) : phase;
    if (!dev->second->on_write(tx_.data(), tx_.size(), fake::now_ns() + hold + phase)) {
      code = 3;
    } else if (!stop) {
      open_ = true;
      open_addr_ = tx_addr_;
      open_wn_ = tx_.size();
      open_ns_ = cost;
    }
  }
  fake::advance_ns(cost + hold + overhead_ns);
  if (code != 0U) {
    ++failed_;
  }
  call_hook(true);
  return code;
}

uint8_t TwoWire::requestFrom(uint8_t addr, size_t n, bool stop) {
  (void)stop;
  if (n == 0U) {
    return 0;
  }
  rx_.clear();
  call_hook(false);
  ++transactions_;
  const bool repeated = open_ && open_addr_ == addr;
  const size_t wn = repeated ? open_wn_ : 0U;
  const uint64_t before = repeated ? open_ns_ : 0U;
  open_ = false;
  const Fault* f = fault(addr);
  const uint64_t hold = f != nullptr ? f->hold_ns : 0U;
  auto dev = devices_.find(addr);
  size_t got = 0;
  uint64_t cost = tilde::drivers::write_read_ns(timing_, wn, 0) - before;
  if (dev != devices_.end() && (f == nullptr || f->request_count != 0)) {
    cost = tilde::drivers::write_read_ns(timing_, wn, n) - before;
    std::vector<uint8_t> buf(n);
    dev->second->on_read(buf.data(), n, fake::now_ns() + hold + cost);
    got = (f != nullptr && f->request_count > 0 && static_cast<size_t>(f->request_count) < n)
              ? static_cast<size_t>(f->request_count)
              : n;
    rx_.insert(rx_.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(got));
  }
  fake::advance_ns(cost + hold + overhead_ns);
  if (got != n) {
    ++failed_;
  }
  call_hook(true);
  return static_cast<uint8_t>(got);  // the core returns uint8_t
}

int TwoWire::read() {
  if (rx_.empty()) {
    return -1;
  }
  const uint8_t b = rx_.front();
  rx_.pop_front();
  return b;
}

// The fake SAMD core's clock, pins and serial ports (see Arduino.h for what each
// models and where in the core's source that behaviour comes from).
#include <Arduino.h>

#include <algorithm>

namespace {

uint64_t g_now_ns = 0;
uint8_t g_mode[64];
uint8_t g_level[64];
bool g_pins_init = false;

void pins_init() {
  if (!g_pins_init) {
    std::fill(g_mode, g_mode + 64, static_cast<uint8_t>(0xFF));
    std::fill(g_level, g_level + 64, static_cast<uint8_t>(0xFF));
    g_pins_init = true;
  }
}

constexpr uint64_t kSendTimeoutNs = 70ULL * 1000000ULL;  // USBCore.cpp TX_TIMEOUT_MS
constexpr uint32_t kMaxSend = 16384;                     // USBDeviceClass::send()

}  // namespace

Serial_ Serial;
Uart Serial1;

unsigned long micros() { return static_cast<uint32_t>(g_now_ns / 1000ULL); }
unsigned long millis() { return static_cast<uint32_t>(g_now_ns / 1000000ULL); }
void delay(unsigned long ms) { g_now_ns += static_cast<uint64_t>(ms) * 1000000ULL; }

void pinMode(uint32_t pin, uint32_t mode) {
  pins_init();
  if (pin < 64U) {
    g_mode[pin] = static_cast<uint8_t>(mode);
  }
}

void digitalWrite(uint32_t pin, uint32_t value) {
  pins_init();
  if (pin < 64U) {
    g_level[pin] = static_cast<uint8_t>(value);
  }
}

namespace fake {

uint64_t now_ns() { return g_now_ns; }
void set_now_ns(uint64_t ns) { g_now_ns = ns; }
void advance_ns(uint64_t ns) { g_now_ns += ns; }

uint8_t pin_mode(uint32_t pin) {
  pins_init();
  return pin < 64U ? g_mode[pin] : 0xFF;
}

uint8_t pin_level(uint32_t pin) {
  pins_init();
  return pin < 64U ? g_level[pin] : 0xFF;
}

// A scripted call: bytes it lets through go to `sink`; returns what write() returns.
size_t scripted(const WriteResult& r, const uint8_t* data, size_t n, std::vector<uint8_t>& sink) {
  switch (r.kind) {
    case WriteResult::MINUS_ONE:
      return static_cast<size_t>(-1);
    case WriteResult::ZERO:
      return 0;
    case WriteResult::PART: {
      const size_t k = std::min(r.bytes, n);
      sink.insert(sink.end(), data, data + k);
      return k;
    }
    case WriteResult::ALL:
      break;
  }
  sink.insert(sink.end(), data, data + n);
  return n;
}

}  // namespace fake

// ---- USB CDC ---------------------------------------------------------------------

void Serial_::update() {
  if (!configured_ && g_now_ns >= configured_at_ns_) {
    configured_ = true;  // SET_CONFIGURATION: initEP() leaves the IN bank empty
  }
  if (armed_ && reading_ && g_now_ns >= armed_at_ns_ + take_ns) {
    deliver();
  }
}

void Serial_::deliver() {
  sessions_.back().insert(sessions_.back().end(), bank_.begin(), bank_.end());
  bank_.clear();
  armed_ = false;
}

bool Serial_::configured() {
  update();
  return configured_;
}

bool Serial_::bank_armed() {
  update();
  return armed_;
}

uint32_t Serial_::send(const uint8_t* data, uint32_t len) {
  if (!configured() || len > kMaxSend) {
    return static_cast<uint32_t>(-1);
  }
  uint32_t written = 0;
  while (len != 0U) {
    update();
    if (armed_) {
      // The previous packet is still in the bank: wait for the host, at most 70 ms.
      if (last_timed_out_) {
        bank_.clear();  // epBank1SetByteCount(ep, 0): the host gets a ZLP instead
        return static_cast<uint32_t>(-1);
      }
      const uint64_t taken = armed_at_ns_ + take_ns;
      if (reading_ && taken <= g_now_ns + kSendTimeoutNs) {
        g_now_ns = std::max(g_now_ns, taken);
        deliver();
      } else {
        g_now_ns += kSendTimeoutNs;
        last_timed_out_ = true;
        ++timeouts_;
        bank_.clear();
        return static_cast<uint32_t>(-1);
      }
    }
    last_timed_out_ = false;
    const uint32_t chunk = len > EPX_SIZE ? static_cast<uint32_t>(EPX_SIZE) : len;
    bank_.assign(data, data + chunk);
    armed_ = true;
    armed_at_ns_ = g_now_ns;
    written += chunk;
    len -= chunk;
    data += chunk;
  }
  return written;
}

size_t Serial_::write(const uint8_t* data, size_t n) {
  const uint64_t start = g_now_ns;
  size_t ret = 0;
  if (!script_.empty()) {
    const fake::WriteResult r = script_.front();
    script_.pop_front();
    ret = fake::scripted(r, data, n, sessions_.back());
  } else {
    // Serial_::write(): send only with the port open, and `uint32_t r`: -1 passes.
    uint32_t r = 0;
    if (line_state_ > 0U) {
      r = send(data, static_cast<uint32_t>(n > kMaxSend + 1U ? kMaxSend + 1U : n));
    }
    if (r == static_cast<uint32_t>(-1)) {
      ret = static_cast<size_t>(-1);  // (size_t)(uint32_t)-1 on the M0's 32-bit size_t
    } else {
      ret = r;
    }
  }
  if (ret <= n) {
    taken_.insert(taken_.end(), data, data + ret);
  }
  calls_.push_back(fake::WriteCall{n, ret, start, g_now_ns - start});
  return ret;
}

int Serial_::available() {
  update();
  return configured_ ? static_cast<int>(rx_.size()) : 0;
}

int Serial_::read() {
  update();
  if (!configured_ || rx_.empty()) {
    return -1;
  }
  const uint8_t b = rx_.front();
  rx_.pop_front();
  return b;
}

Serial_::operator bool() {
  if (millis() < 500UL) {
    return false;
  }
  const bool open = line_state_ > 0U;
  delay(10);
  return open;
}

void Serial_::host_send(const uint8_t* data, size_t n) {
  if (configured()) {
    rx_.insert(rx_.end(), data, data + n);
  }
}

void Serial_::set_host_reading(bool on) {
  update();
  if (on && !reading_) {
    armed_at_ns_ = std::max(armed_at_ns_, g_now_ns);
  }
  reading_ = on;
}

void Serial_::unplug() {
  update();
  reading_ = false;
}

void Serial_::replug(uint64_t enumerate_ns) {
  update();
  configured_ = false;  // bus reset: _usbConfiguration = 0
  configured_at_ns_ = g_now_ns + enumerate_ns;
  armed_ = false;
  bank_.clear();
  rx_.clear();
  sessions_.emplace_back();
  line_state_ = 1;  // _usbLineInfo survives the reset; the new opener asserts DTR
  reading_ = true;
}

void Serial_::close_port() {
  update();
  line_state_ = 0;
  reading_ = false;  // no read requests: an armed packet waits for the next opener
}

void Serial_::open_port() {
  update();
  sessions_.emplace_back();
  line_state_ = 1;
  set_host_reading(true);
}

// ---- SERCOM UART -----------------------------------------------------------------

void Uart::update() {
  while (!tx_.empty() && tx_.front().first <= g_now_ns) {
    wire_.push_back(tx_.front().second);
    tx_.pop_front();
  }
}

int Uart::availableForWrite() {
  update();
  return static_cast<int>(kBuffer - tx_.size());
}

int Uart::read() {
  if (rx_.empty()) {
    return -1;
  }
  const uint8_t b = rx_.front();
  rx_.pop_front();
  return b;
}

size_t Uart::write(uint8_t b) {
  update();
  while (tx_.size() >= kBuffer) {
    g_now_ns = tx_.front().first;  // spin until the interrupt frees a slot
    update();
  }
  uint64_t start = g_now_ns;
  if (any_sent_ && last_start_ns_ + byte_ns() > start) {
    start = last_start_ns_ + byte_ns();
  }
  tx_.emplace_back(start, b);
  last_start_ns_ = start;
  any_sent_ = true;
  update();
  return 1;
}

size_t Uart::write(const uint8_t* data, size_t n) {
  const uint64_t start = g_now_ns;
  size_t ret = 0;
  if (!script_.empty()) {
    const fake::WriteResult r = script_.front();
    script_.pop_front();
    std::vector<uint8_t> through;
    ret = fake::scripted(r, data, n, through);
    for (const uint8_t b : through) {
      write(b);
    }
  } else {
    while (ret < n && write(data[ret]) == 1U) {  // Print::write(buffer, size)
      ++ret;
    }
  }
  calls_.push_back(fake::WriteCall{n, ret, start, g_now_ns - start});
  return ret;
}

const std::vector<uint8_t>& Uart::wire() {
  update();
  return wire_;
}

// Behavioural stand-in for the Adafruit SAMD core (1.7.16) as the Feather board layer
// uses it, so the real main.cpp runs natively. Host test code: std containers allowed.
// Each fake does what that core's source does, failures included (see each class):
//   micros()/millis()  a fake clock the test (and the other fakes) advance
//   Serial (Serial_)   USB CDC: write() 0 with no port open, (size_t)-1 when not
//                      configured or after a 70 ms send timeout, availableForWrite() 63
//   Serial1 (Uart)     350-byte transmit buffer draining at the baud rate; write()
//                      spins (the clock runs) while it is full, and never fails
// Every write() can also be scripted call by call (-1, 0, a part, all).
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <deque>
#include <vector>

#include <sam.h>

// The core's USBDesc.h (reached through Arduino.h there too).
#define CDC_ENDPOINT_IN 3
#define EPX_SIZE 64

#define LOW (0x0)
#define HIGH (0x1)
#define INPUT (0x0)
#define OUTPUT (0x1)

unsigned long micros();
unsigned long millis();
void delay(unsigned long ms);
void pinMode(uint32_t pin, uint32_t mode);
void digitalWrite(uint32_t pin, uint32_t value);

namespace fake {

// Simulated time in ns since the fake board powered up; micros() wraps at 32 bits
// like the M0's unsigned long.
uint64_t now_ns();
void set_now_ns(uint64_t ns);
void advance_ns(uint64_t ns);

// The last pinMode()/digitalWrite() per pin (0xFF: never called).
uint8_t pin_mode(uint32_t pin);
uint8_t pin_level(uint32_t pin);

// A scripted result for one write() call: -1 and 0 send nothing, a part sends the
// first `bytes` bytes, all sends everything (past the port model, straight to the sink).
struct WriteResult {
  enum Kind : uint8_t { MINUS_ONE, ZERO, PART, ALL } kind;
  size_t bytes;  // PART only
};

// What every write() call asked for and got back, for tests.
struct WriteCall {
  size_t asked;
  size_t returned;
  uint64_t start_ns;
  uint64_t took_ns;
};

}  // namespace fake

// USB CDC as Serial_ in cores/arduino/USB/CDC.cpp + USBDeviceClass::send() in
// USBCore.cpp. One IN bank of 64 bytes: a write arms it; the host takes it (after
// `take_ns`) only while it reads. A send that finds the bank still armed waits up to
// 70 ms for the host (the clock runs), then zeroes the bank (the armed packet is lost:
// the host gets a zero-length packet) and returns -1; while that bank stays armed
// later sends return -1 at once. Serial_::write() passes -1 through as
// (uint32_t)-1, which on the M0's 32-bit size_t is (size_t)-1.
class Serial_ {
 public:
  void begin(uint32_t baud) { (void)baud; }
  int available();
  int availableForWrite() { return EPX_SIZE - 1; }  // always: "bank is flushed on every write"
  int read();
  size_t write(const uint8_t* data, size_t n);
  size_t write(uint8_t b) { return write(&b, 1); }
  // As the core: false for the first 500 ms or with no port open, and 10 ms of delay().
  explicit operator bool();

  // ---- the host's side ----------------------------------------------------------
  // Bytes the host sends to the board (delivered while configured).
  void host_send(const uint8_t* data, size_t n);
  // While reading, the host takes an armed bank `take_ns` after it was armed.
  void set_host_reading(bool on);
  // Cable out: the host stops taking packets; the board cannot tell (no VBUS sense).
  void unplug();
  // Cable in: a bus reset (not configured, the IN bank emptied, its packet lost),
  // SET_CONFIGURATION `enumerate_ns` later, and a host application that opens the
  // port (line state DTR) and reads, in a new session.
  void replug(uint64_t enumerate_ns);
  // The host application closes / opens the port (SET_CONTROL_LINE_STATE).
  void close_port();
  void open_port();
  void script(const fake::WriteResult& r) { script_.push_back(r); }

  // Bytes the host received, per session (one per open of the port since power-up).
  const std::vector<std::vector<uint8_t>>& sessions() const { return sessions_; }
  const std::vector<fake::WriteCall>& calls() const { return calls_; }
  // Every byte write() took (reported as sent), in order, delivered or not.
  const std::vector<uint8_t>& taken() const { return taken_; }
  bool configured();
  // BK1RDY of the CDC IN endpoint: armed and not yet taken (the fake samd_hw reads it).
  bool bank_armed();
  uint64_t timeouts() const { return timeouts_; }

  uint64_t take_ns = 20000;

 private:
  void update();
  uint32_t send(const uint8_t* data, uint32_t len);
  void deliver();

  bool configured_ = true;
  uint64_t configured_at_ns_ = 0;
  uint8_t line_state_ = 1;
  bool reading_ = true;
  bool armed_ = false;
  uint64_t armed_at_ns_ = 0;
  std::vector<uint8_t> bank_;
  bool last_timed_out_ = false;
  uint64_t timeouts_ = 0;
  std::deque<uint8_t> rx_;
  std::deque<fake::WriteResult> script_;
  std::vector<std::vector<uint8_t>> sessions_ = std::vector<std::vector<uint8_t>>(1);
  std::vector<fake::WriteCall> calls_;
  std::vector<uint8_t> taken_;
};

// The SERCOM UART as Uart in cores/arduino/Uart.cpp: a 350-byte RingBuffer
// (availableForWrite() = its free space, at most 349), bytes leaving at the baud
// rate (8N1, 10 bit-times a byte); write(byte) spins while the buffer is full and
// always returns 1, so write(buf, n) (Print's loop) returns n.
class Uart {
 public:
  void begin(unsigned long baud) { baud_ = baud; }
  int available() { return static_cast<int>(rx_.size()); }
  int availableForWrite();
  int read();
  size_t write(uint8_t b);
  size_t write(const uint8_t* data, size_t n);
  explicit operator bool() { return true; }

  // ---- the other end ------------------------------------------------------------
  void peer_send(const uint8_t* data, size_t n) { rx_.insert(rx_.end(), data, data + n); }
  // Bytes on the wire so far (sent completely).
  const std::vector<uint8_t>& wire();
  void script(const fake::WriteResult& r) { script_.push_back(r); }
  const std::vector<fake::WriteCall>& calls() const { return calls_; }

 private:
  static constexpr size_t kBuffer = 349;  // RingBufferN<350> holds N - 1
  void update();
  uint64_t byte_ns() const { return 10000000000ULL / (baud_ != 0UL ? baud_ : 1UL); }

  unsigned long baud_ = 0;
  std::deque<uint8_t> rx_;
  std::deque<std::pair<uint64_t, uint8_t>> tx_;  // (time the byte starts on the wire, byte)
  uint64_t last_start_ns_ = 0;
  bool any_sent_ = false;
  std::vector<uint8_t> wire_;
  std::deque<fake::WriteResult> script_;
  std::vector<fake::WriteCall> calls_;
};

extern Serial_ Serial;
extern Uart Serial1;

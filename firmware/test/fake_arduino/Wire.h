// Behavioural stand-in for the Wire library of the Adafruit SAMD core (1.7.16,
// libraries/Wire/Wire.cpp and SERCOM.cpp), with the chips behind it as register-level
// models (firmware/sim/models). What that version really does:
//   write()            stores into a 256-entry RingBuffer (255 bytes); returns how many
//   endTransmission()  0 ok; 2 address NACK (or the bus busy / in an unknown state);
//                      3 data NACK or a bus error. It never returns 1, 4 or 5, and has
//                      no timeout: a chip that holds SCL low stalls the call as long
//                      as it does (forever if it never lets go)
//   requestFrom()      uint8_t: 0 on an address NACK, else every byte asked for
//   read()             -1 once the received bytes are used up
// Faults are scripted per address on top: any code 0..5 (1 and 4 are the AVR core's
// "too long" and "other", 5 its timeout: setWireTimeout(), off by default in 1.8.7),
// fewer bytes from requestFrom(), and extra time a call takes (clock stretching).
// Time goes on the fake clock.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <deque>
#include <map>
#include <vector>

#include "drivers/bus_time.hpp"
#include "models/i2c_device.hpp"

class TwoWire {
 public:
  void begin() { begun_ = true; }
  void setClock(uint32_t hz);
  void beginTransmission(uint8_t addr);
  size_t write(uint8_t b);
  size_t write(const uint8_t* data, size_t n);
  uint8_t endTransmission(bool stop);
  uint8_t endTransmission() { return endTransmission(true); }
  uint8_t requestFrom(uint8_t addr, size_t n, bool stop);
  uint8_t requestFrom(uint8_t addr, size_t n) { return requestFrom(addr, n, true); }
  int available() { return static_cast<int>(rx_.size()); }
  int read();

  // ---- the bus's side -----------------------------------------------------------
  // A fault on one address. end_code < 0: the chip answers as its model does;
  // 0..5: endTransmission() returns it (1..5 without the chip seeing the bytes).
  // request_count < 0: all bytes; else requestFrom() returns that many (0: address
  // NACK). hold_ns: every call to the address takes this much longer.
  struct Fault {
    int end_code = -1;
    int request_count = -1;
    uint64_t hold_ns = 0;
  };
  void attach(uint8_t addr, tilde::sim::I2cDevice* dev) { devices_[addr] = dev; }
  void detach_all() { devices_.clear(); }
  // Until cleared, or for the next `calls` calls to the address (0: until cleared).
  void set_fault(uint8_t addr, const Fault& f, uint32_t calls = 0);
  void clear_faults() { faults_.clear(); }
  // Called with after = false before each transaction and true after it (the test
  // keeps its actuator plants in step with the motor chips).
  using Hook = void (*)(void* ctx, bool after);
  void set_hook(Hook h, void* ctx) {
    hook_ = h;
    hook_ctx_ = ctx;
  }

  bool begun() const { return begun_; }
  uint32_t clock_hz() const { return timing_.clock_hz; }
  uint64_t transactions() const { return transactions_; }
  uint64_t failed() const { return failed_; }
  // The master's own time per call (the SAMD core polls SERCOM flags).
  uint32_t overhead_ns = 3000;

 private:
  struct Active {
    Fault f;
    uint32_t left;  // 0: until cleared
  };
  const Fault* fault(uint8_t addr);
  void call_hook(bool after) {
    if (hook_ != nullptr) {
      hook_(hook_ctx_, after);
    }
  }

  bool begun_ = false;
  tilde::drivers::BusTiming timing_;
  std::map<uint8_t, tilde::sim::I2cDevice*> devices_;
  std::map<uint8_t, Active> faults_;
  bool transmission_begun_ = false;
  uint8_t tx_addr_ = 0;
  std::vector<uint8_t> tx_;
  // After endTransmission(false): the write phase of a transaction still open.
  bool open_ = false;
  uint8_t open_addr_ = 0;
  size_t open_wn_ = 0;
  uint64_t open_ns_ = 0;
  std::deque<uint8_t> rx_;
  Hook hook_ = nullptr;
  void* hook_ctx_ = nullptr;
  uint64_t transactions_ = 0;
  uint64_t failed_ = 0;
};

extern TwoWire Wire;

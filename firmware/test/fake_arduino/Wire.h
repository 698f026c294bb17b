// Compile-only stand-in for the Arduino Wire library (see Arduino.h here).
#pragma once

#include <stddef.h>
#include <stdint.h>

class TwoWire {
 public:
  void begin() {}
  void setClock(uint32_t hz) { (void)hz; }
  void beginTransmission(uint8_t addr) { (void)addr; }
  size_t write(const uint8_t* data, size_t n) {
    (void)data;
    return n;
  }
  uint8_t endTransmission(bool stop) {
    (void)stop;
    return 0;
  }
  size_t requestFrom(uint8_t addr, size_t n, bool stop) {
    (void)addr;
    (void)stop;
    return n;
  }
  int read() { return 0; }
};

extern TwoWire Wire;

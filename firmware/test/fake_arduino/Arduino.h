// The few Arduino declarations the Feather board layer uses, so the host build can
// compile it with our warning flags (Debian has no SAMD core). Compile-only.
#pragma once

#include <stddef.h>
#include <stdint.h>

class FakeSerial {
 public:
  void begin(unsigned long baud) { (void)baud; }
  int available() { return 0; }
  int availableForWrite() { return 64; }
  int read() { return -1; }
  size_t write(const uint8_t* data, size_t n) {
    (void)data;
    return n;
  }
  size_t write(uint8_t b) {
    (void)b;
    return 1;
  }
  explicit operator bool() const { return true; }
};

extern FakeSerial Serial;
extern FakeSerial Serial1;
unsigned long micros();
unsigned long millis();

constexpr uint8_t OUTPUT = 1;
constexpr uint8_t HIGH = 1;
constexpr uint8_t LOW = 0;
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);

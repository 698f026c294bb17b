#include "drivers/bus_time.hpp"

namespace tilde {
namespace drivers {
namespace {

constexpr uint32_t kBitsPerByte = 9;  // 8 data bits + ACK/NACK

// Bytes to bit-times, in 32 bits on every target (size_t is 16 bits on AVR).
uint32_t byte_bits(size_t n) {
  const uint32_t n32 = static_cast<uint32_t>(n);
  return n32 > 0x0FFFFFFFUL ? 0xFFFFFFFFUL : n32 * kBitsPerByte;
}

// bit-times on the wire, then tBUF and the master's gap; ns rounded up, saturating.
// One division for the whole transaction, so a clock whose bit time is not a whole
// number of ns (e.g. 3.4 MHz) is not rounded per bit. Not a per-step path: the budget
// is computed from it when the configuration changes, and the simulator charges it.
uint32_t total_ns(const BusTiming& t, uint32_t bits) {
  const uint32_t hz = t.clock_hz == 0U ? 1U : t.clock_hz;
  const uint64_t wire = (static_cast<uint64_t>(bits) * 1000000000ULL + (hz - 1U)) / hz;
  const uint64_t ns = wire + t.tbuf_ns + t.gap_ns;
  return ns > 0xFFFFFFFFULL ? 0xFFFFFFFFUL : static_cast<uint32_t>(ns);
}

uint32_t add_sat(uint32_t a, uint32_t b) { return a > 0xFFFFFFFFUL - b ? 0xFFFFFFFFUL : a + b; }

}  // namespace

uint32_t write_ns(const BusTiming& t, size_t n) {
  // START, address + n bytes, STOP.
  const uint32_t bits = add_sat(byte_bits(n), 1U + kBitsPerByte + 1U);
  return total_ns(t, bits);
}

uint32_t write_read_ns(const BusTiming& t, size_t wn, size_t rn) {
  // Read phase: address + rn bytes, STOP. Plain read: START before it; otherwise START,
  // address + wn bytes, repeated START.
  uint32_t bits = add_sat(byte_bits(rn), kBitsPerByte + 1U);
  bits = add_sat(bits, 1U);  // START or repeated START before the read address
  if (wn > 0U) {
    bits = add_sat(bits, add_sat(byte_bits(wn), 1U + kBitsPerByte));
  }
  return total_ns(t, bits);
}

}  // namespace drivers
}  // namespace tilde

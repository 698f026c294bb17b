#include "drivers/ads1015.hpp"

namespace tilde {
namespace drivers {
namespace {

// Config register fields.
constexpr uint16_t kOs = 0x8000U;          // write 1: start a single-shot conversion; read 1: idle
constexpr uint16_t kMuxSingle = 0x4000U;   // MUX = 0b100 + channel: AINx against GND
constexpr uint8_t kMuxShift = 12;
constexpr uint8_t kPgaShift = 9;
constexpr uint16_t kModeSingle = 0x0100U;  // single-shot (power-down between conversions)
constexpr uint8_t kRateShift = 5;
constexpr uint16_t kCompQueOff = 0x0003U;  // comparator disabled (ALERT/RDY high-Z)

// Worst-case conversion time: ceil(1.1e6 / SPS) + 25 us, folded at compile time (a
// switch, not a table: on AVR a const table would sit in RAM).
constexpr uint16_t worst_us(uint32_t sps) { return static_cast<uint16_t>((1100000UL + sps - 1U) / sps + 25U); }

uint16_t worst_conversion_us(Ads1015::Rate rate) {
  switch (rate) {
    case Ads1015::Rate::SPS_128:
      return worst_us(128);
    case Ads1015::Rate::SPS_250:
      return worst_us(250);
    case Ads1015::Rate::SPS_490:
      return worst_us(490);
    case Ads1015::Rate::SPS_920:
      return worst_us(920);
    case Ads1015::Rate::SPS_1600:
      return worst_us(1600);
    case Ads1015::Rate::SPS_2400:
      return worst_us(2400);
    case Ads1015::Rate::SPS_3300:
      return worst_us(3300);
  }
  return worst_us(128);  // out-of-range value: the slowest rate's time is always safe
}

}  // namespace

Ads1015::Ads1015(hal::I2cBus& bus, uint8_t addr, Pga pga, Rate rate)
    : bus_(bus), addr_(addr), pga_(pga), rate_(rate), conversion_us_(worst_conversion_us(rate)) {}

uint16_t Ads1015::config_word(uint8_t channel) const {
  const uint16_t mux = static_cast<uint16_t>(kMuxSingle | (static_cast<uint16_t>(channel & 0x03U) << kMuxShift));
  const uint16_t pga = static_cast<uint16_t>((static_cast<uint16_t>(pga_) & 0x07U) << kPgaShift);
  const uint16_t rate = static_cast<uint16_t>((static_cast<uint16_t>(rate_) & 0x07U) << kRateShift);
  return static_cast<uint16_t>(kOs | mux | pga | kModeSingle | rate | kCompQueOff);
}

uint32_t Ads1015::conversion_us() const { return conversion_us_; }

hal::I2cStatus Ads1015::start(uint8_t channel) {
  const uint16_t w = config_word(channel);
  const uint8_t buf[3] = {kRegConfig, static_cast<uint8_t>(w >> 8), static_cast<uint8_t>(w & 0xFFU)};
  return bus_.write(addr_, buf, sizeof buf);
}

hal::I2cStatus Ads1015::ready(bool& done) {
  const uint8_t ptr = kRegConfig;
  uint8_t r[2] = {0, 0};
  const hal::I2cStatus st = bus_.write_read(addr_, &ptr, 1, r, sizeof r);
  if (st == hal::I2cStatus::OK) {
    done = (r[0] & 0x80U) != 0U;
  }
  return st;
}

hal::I2cStatus Ads1015::read(int16_t& counts) {
  const uint8_t ptr = kRegConversion;
  uint8_t r[2] = {0, 0};
  const hal::I2cStatus st = bus_.write_read(addr_, &ptr, 1, r, sizeof r);
  if (st == hal::I2cStatus::OK) {
    // 12-bit two's complement in bits 15:4; sign-extended without relying on >> of a
    // negative value.
    const uint16_t raw = static_cast<uint16_t>((static_cast<uint16_t>(r[0]) << 8) | r[1]);
    const uint16_t v = static_cast<uint16_t>(raw >> 4);
    counts = (v & 0x0800U) != 0U ? static_cast<int16_t>(static_cast<int16_t>(v) - 4096)
                                 : static_cast<int16_t>(v);
  }
  return st;
}

}  // namespace drivers
}  // namespace tilde

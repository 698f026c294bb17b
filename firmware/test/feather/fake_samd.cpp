#include "feather/fake_samd.hpp"

#include <Arduino.h>
#include <string.h>

#include "deltahand_feather/flash_storage.hpp"
#include "deltahand_feather/samd_hw.hpp"

namespace {

uint8_t g_flash[tilde::feather::kFlashBytes];
uint32_t g_programs = 0;
int g_stuck = -1;

}  // namespace

namespace fake_samd {

uint8_t* flash() { return g_flash; }
uint32_t row_programs() { return g_programs; }
void set_stuck_bit(int offset) { g_stuck = offset; }

}  // namespace fake_samd

namespace tilde {
namespace feather {

void read_serial_words(uint32_t (&words)[4]) { memcpy(words, fake_samd::kSerialWords, sizeof words); }

bool usb_tx_pending() { return Serial.bank_armed(); }

const uint8_t* FlashStorage::area() { return g_flash; }

void FlashStorage::program_row(const uint8_t* dst) {
  const size_t off = static_cast<size_t>(dst - g_flash);
  if (off % kRowBytes != 0U || off + kRowBytes > kFlashBytes) {
    return;  // not a row of the area: the real controller would program elsewhere
  }
  memcpy(g_flash + off, row_, kRowBytes);  // erase (all ones), then program row_
  if (g_stuck >= 0 && static_cast<size_t>(g_stuck) < kRowBytes) {
    uint8_t& cell = g_flash[off + static_cast<size_t>(g_stuck)];
    cell = static_cast<uint8_t>(cell | 1U);
  }
  ++g_programs;
}

}  // namespace feather
}  // namespace tilde

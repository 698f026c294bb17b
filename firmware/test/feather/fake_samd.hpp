// Fakes of the Feather's hardware files (samd_hw.cpp, samd_flash.cpp) for the
// board-layer test: the serial number, the USB IN bank (the fake Serial's) and the
// flash rows, in RAM.
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace fake_samd {

// What read_serial_words() returns (board_info() reads it while main.cpp's globals
// are built, before any test runs): bytes 0..15, each word least significant first.
constexpr uint32_t kSerialWords[4] = {0x03020100UL, 0x07060504UL, 0x0B0A0908UL, 0x0F0E0D0CUL};

// The two storage rows as the fake flash holds them (zero, as in a fresh image).
uint8_t* flash();
// Rows erased and programmed so far.
uint32_t row_programs();
// A worn cell: bit 0 of the row's byte `offset` stays 1 after programming (the
// write's verify fails); offset < 0 for none.
void set_stuck_bit(int offset);

}  // namespace fake_samd

// Read-only tables in flash. On the AVR, const data is copied into the 8 KB of RAM
// unless it is PROGMEM and read with LPM; elsewhere flash is simply addressable.
// (avr/pgmspace.h is avr-libc, not Arduino, so the core stays Arduino-free.)
#pragma once

#include <stdint.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define TILDE_ROM PROGMEM
namespace tilde {
inline uint16_t rom_u16(const uint16_t* p) { return pgm_read_word(p); }
}  // namespace tilde
#else
#define TILDE_ROM
namespace tilde {
inline uint16_t rom_u16(const uint16_t* p) { return *p; }
}  // namespace tilde
#endif

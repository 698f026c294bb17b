// Where golden-vector data lives. On the AVR, const data would be copied into the
// 8 KB of RAM, so it stays in flash and is read back with memcpy_P.
#pragma once

#include <stddef.h>
#include <string.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define TILDE_GOLDEN_ROM PROGMEM
inline void golden_copy(void* dst, const void* src, size_t n) { memcpy_P(dst, src, n); }
#else
#define TILDE_GOLDEN_ROM
inline void golden_copy(void* dst, const void* src, size_t n) { memcpy(dst, src, n); }
#endif

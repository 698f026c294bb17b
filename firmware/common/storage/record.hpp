// A versioned, CRC-checked record in Storage: magic u16 | version u8 | length u8 |
// payload | CRC-16 of all that. A record that is missing, of another version or
// length, or fails its CRC reads as absent, so the caller falls back to defaults.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "storage/storage.hpp"

namespace tilde {

constexpr size_t kRecordOverhead = 6;

enum class RecordStatus : uint8_t { OK, MISSING, BAD_VERSION, BAD_CRC, IO_ERROR };

RecordStatus record_load(Storage& s, uint16_t addr, uint16_t magic, uint8_t version, uint8_t* payload, size_t len);
bool record_store(Storage& s, uint16_t addr, uint16_t magic, uint8_t version, const uint8_t* payload, size_t len);

}  // namespace tilde

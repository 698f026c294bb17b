// Firmware version reported in INFO (both boards share the portable core's version).
#pragma once

#include <stdint.h>

namespace tilde {
constexpr uint8_t kFwMajor = 0;
constexpr uint8_t kFwMinor = 2;
constexpr uint8_t kFwPatch = 0;
}  // namespace tilde

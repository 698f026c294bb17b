// The checks every board makes on a CONFIG_GET/CONFIG_SET before touching its config:
// the parameter exists for this board, the index fits, and (for a write) it is writable
// and within the schema's limits. The board's own cross-checks come after.
#pragma once

#include <stdint.h>

#include "protocol/messages.gen.hpp"

namespace tilde {
namespace proto {

// board: kBoardDeltaHand or kBoardTeleHand.
inline Error param_lookup(uint16_t id, uint8_t index, uint8_t board, ParamInfo& info) {
  if (!param_info(id, info) || (info.boards & board) == 0U) {
    return Error::UNKNOWN_PARAM;
  }
  if (info.per_joint ? index >= kJoints : index != 0U) {
    return Error::BAD_INDEX;
  }
  return Error::NONE;
}

inline Error param_check_read(uint16_t id, uint8_t index, uint8_t board) {
  ParamInfo info{};
  return param_lookup(id, index, board, info);
}

// The schema's write_modes: may a CONFIG_SET write `id` in `mode`? Checked before
// anything else; an unknown parameter passes here and fails the lookup after.
inline bool param_mode_ok(uint16_t id, Mode mode) {
  return (param_write_modes(id) & (1U << static_cast<unsigned>(mode))) != 0U;
}

// `detail` names what is wrong: the parameter, or the index for BAD_INDEX.
inline Error param_check_write(uint16_t id, uint8_t index, int32_t value, uint8_t board, uint16_t& detail) {
  detail = id;
  ParamInfo info{};
  const Error e = param_lookup(id, index, board, info);
  if (e != Error::NONE) {
    if (e == Error::BAD_INDEX) {
      detail = index;
    }
    return e;
  }
  if (info.read_only) {
    return Error::READ_ONLY;
  }
  if (value < info.min || value > info.max) {
    return Error::OUT_OF_RANGE;
  }
  return Error::NONE;
}

}  // namespace proto
}  // namespace tilde

#include "check.hpp"
#include "protocol/messages.gen.hpp"
#include "protocol/reflect.gen.hpp"
#include "protocol/wire.hpp"
#include "test_util.hpp"

using namespace tilde::proto;

TEST_CASE("wire helpers are little-endian and width-exact on this target") {
  uint8_t b[8];
  put_u16(b, 0xA1B2U);
  CHECK_EQ(b[0], 0xB2U);
  CHECK_EQ(b[1], 0xA1U);
  CHECK_EQ(get_u16(b), 0xA1B2U);
  put_i16(b, -2);
  CHECK_EQ(get_i16(b), -2);
  CHECK_EQ(get_u16(b), 0xFFFEU);
  put_u32(b, 0xDEADBEEFUL);
  CHECK_EQ(b[0], 0xEFU);
  CHECK_EQ(b[3], 0xDEU);
  CHECK_EQ(get_u32(b), 0xDEADBEEFUL);
  put_i32(b, INT32_MIN);
  CHECK_EQ(get_i32(b), INT32_MIN);
  put_u64(b, 0x0102030405060708ULL);
  CHECK_EQ(b[0], 0x08U);
  CHECK_EQ(b[7], 0x01U);
  CHECK_EQ(get_u64(b), 0x0102030405060708ULL);
  put_i64(b, INT64_MIN + 1);
  CHECK_EQ(get_i64(b), INT64_MIN + 1);
  // The top byte set must not overflow a 16-bit int on the AVR.
  b[0] = 0xFF;
  b[1] = 0xFF;
  CHECK_EQ(get_u16(b), 0xFFFFU);
}

TEST_CASE("JOINT_STATE packs extremes and unpacks them exactly") {
  JointState m;
  m.mcu_time_us = 0xFFFFFFFFUL;
  for (size_t i = 0; i < kJoints; ++i) {
    m.position_um[i] = static_cast<int16_t>(i % 2U == 0U ? INT16_MIN : INT16_MAX);
    m.target_um[i] = static_cast<int16_t>(20000 - static_cast<int16_t>(i));
    m.effort[i] = static_cast<int16_t>(-1000 + static_cast<int16_t>(i) * 150);
  }
  m.mode = static_cast<uint8_t>(Mode::ESTOP);
  m.fault_flags = 0x8001U;
  uint8_t p[JointState::kPayloadSize];
  pack(m, p);
  JointState back;
  REQUIRE(unpack(p, sizeof p, back));
  CHECK_EQ(back.mcu_time_us, 0xFFFFFFFFUL);
  for (size_t i = 0; i < kJoints; ++i) {
    CHECK_EQ(back.position_um[i], m.position_um[i]);
    CHECK_EQ(back.target_um[i], m.target_um[i]);
    CHECK_EQ(back.effort[i], m.effort[i]);
  }
  CHECK_EQ(back.mode, 3U);
  CHECK_EQ(back.fault_flags, 0x8001U);
  CHECK_FALSE(unpack(p, sizeof p - 1U, back));
}

TEST_CASE("payload sizes come from the schema and fit the frame") {
  CHECK_EQ(payload_size(msg_id::kJointState), 79);
  CHECK_EQ(payload_size(msg_id::kSetTargets), 24);
  CHECK_EQ(payload_size(0xEE), -1);
  CHECK_EQ(payload_size(0x00), -1);
  test_util::FirstFail fits, known;
  for (unsigned id = 0; id < 256U; ++id) {
    const long i = static_cast<long>(id);
    fits.note(payload_size(static_cast<uint8_t>(id)) <= static_cast<int>(kMaxPayload), i);
    known.note((payload_size(static_cast<uint8_t>(id)) < 0) == (value_count(static_cast<uint8_t>(id)) < 0), i);
  }
  CHECK_EQ(fits.at, -1L);  // the first id that breaks it
  CHECK_EQ(known.at, -1L);
  CHECK_EQ(kMaxFrame, kHeaderSize + kMaxPayload + kCrcSize);
}

TEST_CASE("enums validate and params carry their limits") {
  CHECK(is_valid_mode(3));
  CHECK_FALSE(is_valid_mode(4));
  CHECK(is_valid_fault_code(0));
  ParamInfo info;
  REQUIRE(param_info(param::kTargetMaxUm, info));
  CHECK_EQ(info.min, 0);
  CHECK_EQ(info.max, 20000);
  CHECK(info.per_joint);
  CHECK_EQ(info.boards, kBoardDeltaHand);
  CHECK_EQ(param_default(param::kTargetMaxUm, 3), 19000);
  CHECK_EQ(param_default(param::kCalJointMap, 0), 6);
  CHECK_EQ(param_default(param::kCalJointMap, 11), 10);
  CHECK_FALSE(param_info(0xFFFF, info));
}

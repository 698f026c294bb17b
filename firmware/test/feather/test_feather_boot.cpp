// The Feather board layer's setup() and the pieces behind its hardware files: the
// chips configured and the motors coasting, INFO's serial number, the config record
// in the (fake) flash rows, the twin UART.
#include <Arduino.h>
#include <Wire.h>

#include "check.hpp"
#include "deltahand_feather/board_map.hpp"
#include "deltahand_feather/flash_storage.hpp"
#include "feather/fake_samd.hpp"
#include "feather/rig.hpp"

using feather_test::Decoded;
using feather_test::Frame;
using feather_test::Rig;
using tilde::proto::JointState;
using tilde::proto::Mode;

namespace {

template <typename M>
bool last(const Decoded& d, M& m) {
  for (auto it = d.frames.rbegin(); it != d.frames.rend(); ++it) {
    if (feather_test::unpack(*it, m)) {
      return true;
    }
  }
  return false;
}

// The ACK or NACK that names the request (id and seq).
uint8_t ack_or_nack(const Decoded& d, uint8_t request_id, uint16_t request_seq, uint8_t& error) {
  for (auto it = d.frames.rbegin(); it != d.frames.rend(); ++it) {
    tilde::proto::Ack a;
    tilde::proto::Nack n;
    if (feather_test::unpack(*it, a) && a.request_id == request_id && a.request_seq == request_seq) {
      return a.kId;
    }
    if (feather_test::unpack(*it, n) && n.request_id == request_id && n.request_seq == request_seq) {
      error = n.error;
      return n.kId;
    }
  }
  return 0;
}

void config_set(Rig& rig, uint16_t param, uint8_t index, int32_t value) {
  tilde::proto::ConfigSet s;
  s.param = param;
  s.index = index;
  s.value = value;
  rig.send(s);
}

uint16_t config_store(Rig& rig, tilde::proto::ConfigAction a) {
  tilde::proto::ConfigStore s;
  s.action = static_cast<uint8_t>(a);
  return rig.send(s);
}

}  // namespace

TEST_CASE("feather boot: setup() configures the chips with the motors coasting and INFO has the serial number") {
  Rig rig;
  rig.boot();
  CHECK_EQ(fake::pin_mode(tilde::board::kPinLed), OUTPUT);
  CHECK(Wire.begun());
  for (uint8_t b = 0; b < tilde::drivers::kMotorBoards; ++b) {
    CHECK_FALSE(rig.pca(b).asleep());
    CHECK_EQ(rig.pca(b).reg(0xFE), 3U);  // PRE_SCALE: 25 MHz / (4096 x 1600 Hz) - 1
  }
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    CHECK_EQ(rig.drive(j), 0.0);
  }
  tilde::proto::Hello h{};
  h.host_protocol_version = tilde::proto::kProtocolVersion;
  h.host_schema_hash = tilde::proto::kSchemaHash;
  const uint16_t hello_seq = rig.send(h);
  rig.run_for_ms(100);
  CHECK_EQ(Wire.clock_hz(), 400000U);

  const Decoded d = rig.host();
  CHECK_EQ(d.counters.errors(), 0U);
  tilde::proto::Info info{};
  REQUIRE(last(d, info));
  CHECK_EQ(info.request_seq, hello_seq);
  CHECK_EQ(info.board_kind, static_cast<uint8_t>(tilde::proto::BoardKind::DELTAHAND));
  for (uint8_t i = 0; i < 16; ++i) {
    CHECK_EQ(info.board_uid[i], i);  // fake_samd::kSerialWords
  }
  size_t states = 0;
  JointState js{};
  for (const Frame& f : d.frames) {
    states += feather_test::unpack(f, js) ? 1U : 0U;
  }
  CHECK_GE(states, 24U);  // 250 Hz
  REQUIRE(last(d, js));
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    CHECK(js.position_um[j] > 9700);  // the plants start at 10 mm
    CHECK(js.position_um[j] < 10300);
    CHECK_EQ(js.effort[j], 0);
  }
  CHECK_EQ(js.fault_flags, 0U);
  CHECK_EQ(fake::pin_level(tilde::board::kPinLed), LOW);
}

TEST_CASE("feather flash: SAVE programs the rows and LOAD reads them back and a worn cell is a STORAGE error") {
  Rig rig;
  rig.boot();
  rig.run_for_ms(20);
  config_set(rig, tilde::proto::param::kKp, 3, 1234);
  uint16_t seq = config_store(rig, tilde::proto::ConfigAction::SAVE);
  rig.run_for_ms(20);
  uint8_t err = 0;
  CHECK_EQ(ack_or_nack(rig.host(), tilde::proto::ConfigStore::kId, seq, err), tilde::proto::Ack::kId);
  CHECK_GT(fake_samd::row_programs(), 0U);
  CHECK_EQ(fake_samd::flash()[0], 0x44U);  // the record's magic, "DH"
  CHECK_EQ(fake_samd::flash()[1], 0x48U);

  config_set(rig, tilde::proto::param::kKp, 3, 999);
  seq = config_store(rig, tilde::proto::ConfigAction::LOAD);
  tilde::proto::ConfigGet g{};
  g.param = tilde::proto::param::kKp;
  g.index = 3;
  const uint16_t get_seq = rig.send(g);
  rig.run_for_ms(20);
  CHECK_EQ(ack_or_nack(rig.host(), tilde::proto::ConfigStore::kId, seq, err), tilde::proto::Ack::kId);
  tilde::proto::ConfigValue v{};
  REQUIRE(last(rig.host(), v));
  CHECK_EQ(v.request_seq, get_seq);
  CHECK_EQ(v.value, 1234);

  fake_samd::set_stuck_bit(0);  // the magic's first byte reads back 0x45
  seq = config_store(rig, tilde::proto::ConfigAction::SAVE);
  rig.run_for_ms(20);
  CHECK_EQ(ack_or_nack(rig.host(), tilde::proto::ConfigStore::kId, seq, err), tilde::proto::Nack::kId);
  CHECK_EQ(err, static_cast<uint8_t>(tilde::proto::Error::STORAGE));

  // FlashStorage's own verify says so too (config_save's read-back is a second net),
  // and a write across the two rows keeps both rows' other bytes.
  tilde::feather::FlashStorage fs;
  const uint8_t magic[2] = {0x44, 0x48};
  CHECK_FALSE(fs.write(0, magic, 2));
  fake_samd::set_stuck_bit(-1);
  CHECK(fs.write(0, magic, 2));
  const uint8_t before = fake_samd::flash()[251];
  const uint8_t span[8] = {1, 2, 3, 4, 5, 6, 7, 8};
  CHECK(fs.write(252, span, sizeof span));
  uint8_t back[10] = {};
  CHECK(fs.read(251, back, sizeof back));
  CHECK_EQ(back[0], before);
  for (size_t i = 0; i < sizeof span; ++i) {
    CHECK_EQ(back[1 + i], span[i]);
  }
  CHECK_EQ(back[9], fake_samd::flash()[260]);
  CHECK_FALSE(fs.write(510, span, 3));  // past the two rows
}

TEST_CASE("feather twin: SET_TARGETS on Serial1 drive the joints in TWIN mode") {
  Rig rig;
  rig.boot();
  rig.run_for_ms(50);
  config_set(rig, tilde::proto::param::kTwinEnable, 0, 1);
  rig.run_for_ms(20);
  tilde::proto::SetTargets t;
  for (int16_t& um : t.target_um) {
    um = 13000;
  }
  uint8_t wire[tilde::proto::kMaxWireFrame];
  for (uint16_t seq = 0; seq < 100; ++seq) {
    const size_t n = tilde::proto::encode_message(t, seq, wire, sizeof wire);
    Serial1.peer_send(wire, n);
    rig.run_for_ms(10);
  }
  JointState js{};
  REQUIRE(last(rig.host(), js));
  CHECK_EQ(js.mode, static_cast<uint8_t>(Mode::TWIN));
  for (uint8_t j = 0; j < tilde::proto::kJoints; ++j) {
    CHECK(rig.plant(j).position_mm() > 12.5);
    CHECK(rig.plant(j).position_mm() < 13.5);
  }
  CHECK(Serial1.wire().empty());  // the DeltaHand sends nothing on the twin link
  CHECK_EQ(rig.limit_violations(), 0U);
}

// The TeleHand's behaviour, through its byte interfaces, as the board would see it.
#include "board_fakes.hpp"
#include "check.hpp"
#include "protocol/frame.hpp"
#include "storage/record.hpp"
#include "telehand/telehand_app.hpp"

using namespace tilde;
using namespace tilde::proto;
using telehand::App;
using telehand::Scan;

namespace {

using board_fakes::Captured;
using board_fakes::drain;
using board_fakes::RamStorage;
using board_fakes::send;

Scan make_scan(uint16_t base) {
  Scan s;
  s.t_us = 0;
  for (size_t i = 0; i < telehand::kSliders; ++i) {
    s.raw[i] = static_cast<uint16_t>(base + 50U * i);
  }
  return s;
}

RamStorage g_storage;
Captured g_cap;
// One instance: begin() is a full reset, and 8 KB of AVR RAM holds one App.
telehand::Queue g_host_q;
telehand::Queue g_twin_q;
App g_app(g_storage, g_host_q, g_twin_q);

void set_param(App& app, uint16_t param, uint8_t index, int32_t value) {
  ConfigSet s;
  s.param = param;
  s.index = index;
  s.value = value;
  send(app, s);
}

}  // namespace

TEST_CASE("telehand: a blank EEPROM gives defaults and raises the flag") {
  g_storage.erase();
  App& app = g_app;
  app.begin(12345);
  CHECK((app.status() & status::kCalibrationDefaults) != 0U);
  CHECK_EQ(app.config().scan_hz, 1000U);
  CHECK_EQ(app.config().joint_map[0], 6U);
  send(app, Hello{kProtocolVersion, kSchemaHash});
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 1U);
  REQUIRE(g_cap.id[0] == Info::kId);
  Info info;
  REQUIRE(unpack(g_cap.payload[0], g_cap.len[0], info));
  CHECK_EQ(info.schema_hash, kSchemaHash);
  CHECK_EQ(info.board_kind, static_cast<uint8_t>(BoardKind::TELEHAND));
  CHECK((info.status & status::kCalibrationDefaults) != 0U);
}

TEST_CASE("telehand: scans become calibrated SLIDERS at the stream rate, in joint order") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  set_param(app, param::kFilterCutoffHz, 0, 0);  // no low-pass: exact values
  set_param(app, param::kDeadbandCounts, 0, 0);
  set_param(app, param::kCalRawMin, 2, 100);
  set_param(app, param::kCalRawMax, 2, 900);
  set_param(app, param::kCalInvert, 5, 1);
  drain(app.host_tx(), g_cap);
  CHECK_EQ(g_cap.n, 5U);
  size_t frames = 0;
  for (int k = 0; k < 10; ++k) {
    app.on_scan(make_scan(200));
    app.poll();
    drain(app.host_tx(), g_cap);
    frames += g_cap.n;
    if (g_cap.n == 1U) {
      Sliders s;
      REQUIRE(unpack(g_cap.payload[0], g_cap.len[0], s));
      CHECK_EQ(s.raw[0], 200U);
      // Slider 0 drives joint 6 (reference map); raw 200 of 0..1023 -> 3910 um.
      CHECK_EQ(s.joint_um[6], 3910);
      // Slider 2 (raw 300, calibrated 100..900) drives joint 7: 5000 um.
      CHECK_EQ(s.joint_um[7], 5000);
      // Slider 5 (raw 450, inverted) drives joint 4: 20000 - 8798.
      CHECK_EQ(s.joint_um[4], 20000 - 8798);
    }
  }
  CHECK_EQ(frames, 10U);  // 1000 Hz of 1000 Hz scans
  CHECK(app.twin_tx().empty());
}

TEST_CASE("telehand: CONFIG errors are precise and change nothing") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  set_param(app, param::kScanHz, 0, 99);           // below the schema minimum
  set_param(app, param::kHostBaud, 0, 4800);       // below the schema minimum
  set_param(app, param::kKp, 0, 10);               // a DeltaHand parameter
  set_param(app, param::kCalRawMin, 12, 0);        // index out of range
  set_param(app, param::kAdcClockKhz, 0, 125);     // 1000 Hz x 12 x 13 clocks > 80 % of 125 kHz
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 5U);
  const Error expect[5] = {Error::OUT_OF_RANGE, Error::OUT_OF_RANGE, Error::UNKNOWN_PARAM, Error::BAD_INDEX,
                           Error::OUT_OF_RANGE};
  for (size_t i = 0; i < 5; ++i) {
    REQUIRE(g_cap.id[i] == Nack::kId);
    Nack n;
    REQUIRE(unpack(g_cap.payload[i], g_cap.len[i], n));
    CHECK_EQ(n.error, static_cast<uint8_t>(expect[i]));
    CHECK_EQ(n.request_id, ConfigSet::kId);
    CHECK_EQ(n.request_seq, 1U);  // set_param sends seq 1
  }
  CHECK_EQ(app.config().scan_hz, 1000U);
  CHECK_EQ(app.config().oversample, 1U);
  CHECK_EQ(app.config().adc_clock_khz, 1000U);
  set_param(app, param::kAdcClockKhz, 0, 300);  // not one of the four clocks
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 1U);
  Nack bad;
  REQUIRE(unpack(g_cap.payload[0], g_cap.len[0], bad));
  CHECK_EQ(bad.error, static_cast<uint8_t>(Error::BAD_VALUE));
}

TEST_CASE("telehand: a saved calibration survives a reset; a corrupt one falls back") {
  g_storage.erase();
  {
    App& app = g_app;
    app.begin(1);
    set_param(app, param::kCalRawMax, 3, 777);
    ConfigStore st;
    st.action = static_cast<uint8_t>(ConfigAction::SAVE);
    send(app, st);
    drain(app.host_tx(), g_cap);
    REQUIRE(g_cap.n == 2U);
    CHECK_EQ(g_cap.id[1], Ack::kId);
    CHECK_EQ(app.status() & status::kCalibrationDefaults, 0U);
  }
  {
    App& again = g_app;
    again.begin(2);
    CHECK_EQ(again.config().raw_max[3], 777U);
    CHECK_EQ(again.status() & status::kCalibrationDefaults, 0U);
  }
  g_storage.mem[telehand::kConfigAddr + 10U] ^= 0x40U;  // one bit flipped in the payload
  {
    App& corrupt = g_app;
    corrupt.begin(3);
    CHECK_EQ(corrupt.config().raw_max[3], 1023U);
    CHECK((corrupt.status() & status::kCalibrationDefaults) != 0U);
  }
}

TEST_CASE("telehand: SAVE refuses a joint map that is not a permutation") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  set_param(app, param::kCalJointMap, 0, 8);  // slider 0 and slider 1 both drive joint 8
  ConfigStore st;
  st.action = static_cast<uint8_t>(ConfigAction::SAVE);
  send(app, st);
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 2U);
  REQUIRE(g_cap.id[1] == Nack::kId);
  Nack n;
  REQUIRE(unpack(g_cap.payload[1], g_cap.len[1], n));
  CHECK_EQ(n.error, static_cast<uint8_t>(Error::BAD_VALUE));
  CHECK_EQ(n.detail, param::kCalJointMap);
}

TEST_CASE("telehand: twin mode forwards SET_TARGETS at the twin rate") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  set_param(app, param::kTwinHz, 0, 500);
  SetMode m;
  m.mode = static_cast<uint8_t>(Mode::TWIN);
  send(app, m);
  drain(app.host_tx(), g_cap);
  CHECK_EQ(g_cap.id[g_cap.n - 1U], Ack::kId);
  size_t twin = 0;
  for (int k = 0; k < 40; ++k) {
    app.on_scan(make_scan(400));
    app.poll();
    drain(app.twin_tx(), g_cap);
    twin += g_cap.n;
    drain(app.host_tx(), g_cap);
  }
  CHECK_EQ(twin, 20U);  // 500 Hz of 1000 Hz scans
  CHECK((app.status() & status::kTwinEnabled) != 0U);
  m.mode = static_cast<uint8_t>(Mode::POSITION);
  send(app, m);
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 1U);
  CHECK_EQ(g_cap.id[0], Nack::kId);
}

TEST_CASE("telehand: garbage on the host link is counted and the board still answers") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  const uint8_t junk[] = {0x11, 0x22, 0x00, 0x05, 0x01, 0x02, 0x00, 0xFF, 0x00};
  app.on_host_bytes(junk, sizeof junk, 10);
  Ping p;
  p.token = 77;
  p.host_time_us = 123;
  send(app, p);
  StatsGet g;
  g.port = static_cast<uint8_t>(Port::HOST);
  send(app, g);
  drain(app.host_tx(), g_cap);
  REQUIRE(g_cap.n == 2U);
  REQUIRE(g_cap.id[0] == Pong::kId);
  Pong r;
  REQUIRE(unpack(g_cap.payload[0], g_cap.len[0], r));
  CHECK_EQ(r.token, 77U);
  Stats s;
  REQUIRE(unpack(g_cap.payload[1], g_cap.len[1], s));
  CHECK_EQ(s.err_short + s.err_cobs, 3U);
  CHECK_EQ(s.rx_frames, 2U);  // PING and STATS_GET
}

TEST_CASE("telehand: a SLIDERS frame the loop had no time for is sent late, never lost") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  drain(app.host_tx(), g_cap);
  for (int k = 0; k < 3; ++k) {
    app.on_scan(make_scan(300));  // no poll() in between: the loop was busy
  }
  app.poll();
  drain(app.host_tx(), g_cap);
  CHECK_EQ(g_cap.n, 3U);
  for (size_t i = 0; i < g_cap.n; ++i) {
    CHECK_EQ(g_cap.id[i], Sliders::kId);
  }
}

TEST_CASE("telehand: only sampler settings re-arm the sampler") {
  g_storage.erase();
  App& app = g_app;
  app.begin(1);
  CHECK(app.take_sampler_change());
  CHECK_FALSE(app.take_sampler_change());
  set_param(app, param::kCalInvert, 2, 1);
  CHECK_FALSE(app.take_sampler_change());
  set_param(app, param::kSliderPin, 2, 15);
  CHECK(app.take_sampler_change());
  set_param(app, param::kScanHz, 0, 1250);
  CHECK(app.take_sampler_change());
  drain(app.host_tx(), g_cap);
}

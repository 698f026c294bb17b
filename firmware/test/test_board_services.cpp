// The board services (services/board_services.hpp) on a small fake board: every
// request's checks in their order, what each reply carries, and where the app's own
// part comes in.
#include "board_fakes.hpp"
#include "check.hpp"
#include "link/tx_queue.hpp"
#include "protocol/frame.hpp"
#include "services/board_services.hpp"

using namespace tilde;
using namespace tilde::proto;
using board_fakes::Captured;
using board_fakes::drain;
using board_fakes::RamStorage;
using board_fakes::send;

namespace fake {

// Three parameters: 1 is free, 2 is refused by the gate, 3 takes but its effect fails.
// config_set refuses values above 100 and names 99.
constexpr uint16_t kFree = 1;
constexpr uint16_t kGated = 2;
constexpr uint16_t kEffect = 3;

struct Config {
  int32_t value[4];
};

void config_defaults(Config& c) {
  for (int32_t& v : c.value) {
    v = 7;
  }
}

Error config_get(const Config& c, uint16_t param, uint8_t index, int32_t& value) {
  if (param == 0U || param > 3U) {
    return Error::UNKNOWN_PARAM;
  }
  if (index != 0U) {
    return Error::BAD_INDEX;
  }
  value = c.value[param];
  return Error::NONE;
}

Error config_set(Config& c, uint16_t param, uint8_t index, int32_t value, uint16_t& detail) {
  int32_t old = 0;
  const Error e = config_get(c, param, index, old);
  if (e != Error::NONE) {
    detail = param;
    return e;
  }
  if (value > 100) {
    detail = 99;
    return Error::OUT_OF_RANGE;
  }
  c.value[param] = value;
  return Error::NONE;
}

// One byte of marker, then the four values' low bytes.
bool config_save(Storage& s, const Config& c) {
  uint8_t b[5] = {0xA5, 0, 0, 0, 0};
  for (size_t i = 0; i < 4U; ++i) {
    b[i + 1U] = static_cast<uint8_t>(c.value[i]);
  }
  return s.write(0, b, sizeof b);
}

bool config_load(Storage& s, Config& c) {
  uint8_t b[5];
  if (!s.read(0, b, sizeof b) || b[0] != 0xA5) {
    return false;
  }
  for (size_t i = 0; i < 4U; ++i) {
    c.value[i] = b[i + 1U];
  }
  return true;
}

using HostQueue = TxQueue<256>;
using TwinQueue = TxQueue<16>;

template <bool LoadClears>
class Board;

template <bool LoadClears>
using Services = services::BoardServices<Board<LoadClears>, Config, HostQueue, TwinQueue>;

template <bool LoadClears>
class Board : public Services<LoadClears> {
 public:
  Board(Storage& s, HostQueue& h, TwinQueue& t) : Services<LoadClears>(s, h, t) {}
  void begin() {
    this->boot_links();
    this->boot_config();
  }
  uint16_t status() const { return static_cast<uint16_t>(this->config_status() | 0x100U); }
  bool defaults_flag() const { return this->calibration_defaults_; }

  bool locked = false;  // CONFIG_STORE refused with detail 77
  int applied = 0;
  uint32_t cleared_mask = 0xFFFFFFFFUL;
  int own_requests = 0;

 private:
  friend Services<LoadClears>;
  static constexpr bool kLoadClearsDefaults = LoadClears;
  static BoardKind kind() { return BoardKind::DELTAHAND; }
  const services::Uid& uid() const { return uid_; }
  static uint32_t capabilities() { return 0x55U; }
  static proto::Mode mode() { return proto::Mode::IDLE; }
  void apply_config() { ++applied; }
  void loop_stats(Stats& s) const { s.loop_hz = 321; }
  bool request(const FrameView& f, uint32_t now_us) {
    (void)now_us;
    if (f.id != SetMode::kId) {
      return false;
    }
    ++own_requests;
    this->host_.ack(f);
    return true;
  }
  Error config_gate(uint16_t param) const { return param == kGated ? Error::BAD_MODE : Error::NONE; }
  Error config_effect(uint16_t param, uint32_t now_us) {
    (void)now_us;
    return param == kEffect ? Error::BUSY : Error::NONE;
  }
  Error store_gate(uint8_t action, uint16_t& detail) const {
    if (locked) {
      detail = static_cast<uint16_t>(77U + action);
      return Error::BAD_MODE;
    }
    return Error::NONE;
  }
  void faults_cleared(uint16_t mask) { cleared_mask = mask; }

  uint8_t uid_[16] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16};
};

}  // namespace fake

namespace {

RamStorage g_storage;
Captured g_cap;
fake::HostQueue g_host_q;
fake::TwinQueue g_twin_q;
fake::Board<true> g_board(g_storage, g_host_q, g_twin_q);
RamStorage g_storage_keeps;
fake::Board<false> g_keeps(g_storage_keeps, g_host_q, g_twin_q);  // LOAD keeps the flag

template <typename M>
bool reply(size_t i, M& m) {
  return i < g_cap.n && g_cap.id[i] == M::kId && unpack(g_cap.payload[i], g_cap.len[i], m);
}

// Sends `m` with a seq of its own, unlike the board's counter; returns the seq.
uint16_t g_seq = 0x5A00;
template <typename B, typename M>
uint16_t request(B& b, const M& m) {
  g_seq = static_cast<uint16_t>(g_seq + 0x101U);
  send(b, m, g_seq);
  return g_seq;
}

// The one reply to `m`, as a NACK naming it: its error and detail.
template <typename B, typename M>
bool nacked(B& b, const M& m, Error e, uint16_t detail) {
  const uint16_t seq = request(b, m);
  drain(g_host_q, g_cap);
  Nack n{};
  return g_cap.n == 1U && reply(0, n) && n.request_id == M::kId && n.request_seq == seq &&
         n.error == static_cast<uint8_t>(e) && n.detail == detail;
}

template <typename B, typename M>
bool acked(B& b, const M& m) {
  const uint16_t seq = request(b, m);
  drain(g_host_q, g_cap);
  Ack a{};
  return g_cap.n == 1U && reply(0, a) && a.request_id == M::kId && a.request_seq == seq;
}

ConfigSet set(uint16_t param, int32_t value, uint8_t index = 0) {
  ConfigSet s{};
  s.param = param;
  s.index = index;
  s.value = value;
  return s;
}

ConfigStore store(ConfigAction a) {
  ConfigStore s{};
  s.action = static_cast<uint8_t>(a);
  return s;
}

}  // namespace

TEST_CASE("board services: INFO from the app's kind, uid, capabilities and status") {
  g_storage.erase();
  g_board.begin();
  const uint16_t hello_seq = request(g_board, Hello{kProtocolVersion, kSchemaHash});
  drain(g_host_q, g_cap);
  Info info{};
  REQUIRE(reply(0, info));
  CHECK_EQ(info.request_seq, hello_seq);
  CHECK_EQ(info.board_kind, static_cast<uint8_t>(BoardKind::DELTAHAND));
  CHECK_EQ(info.board_uid[15], 16U);
  CHECK_EQ(info.capabilities, 0x55U);
  CHECK_EQ(info.status, status::kCalibrationDefaults | 0x100U);  // no record: defaults
  CHECK_EQ(info.schema_hash, kSchemaHash);
  Ping p{};
  p.token = 9;
  const uint16_t ping_seq = request(g_board, p);
  drain(g_host_q, g_cap);
  Pong pong{};
  REQUIRE(reply(0, pong));
  CHECK_EQ(pong.request_seq, ping_seq);
  CHECK_EQ(pong.token, 9U);
  CHECK_EQ(pong.mcu_rx_us, 1000U);
}

TEST_CASE("board services: CONFIG_SET checks the gate, then the value, then the effect") {
  g_storage.erase();
  g_board.begin();
  g_board.applied = 0;
  CHECK(nacked(g_board, set(fake::kGated, 500), Error::BAD_MODE, fake::kGated));  // the gate first
  CHECK(nacked(g_board, set(fake::kFree, 500), Error::OUT_OF_RANGE, 99));        // the board's detail
  CHECK(nacked(g_board, set(9, 1), Error::UNKNOWN_PARAM, 9));
  CHECK_EQ(g_board.applied, 0);
  CHECK_EQ(g_board.status() & status::kConfigDirty, 0U);
  // The effect fails after the write took: NACK naming the parameter, the value kept.
  CHECK(nacked(g_board, set(fake::kEffect, 42), Error::BUSY, fake::kEffect));
  CHECK_EQ(g_board.config().value[fake::kEffect], 42);
  CHECK_EQ(g_board.applied, 1);
  CHECK_NE(g_board.status() & status::kConfigDirty, 0U);
  const uint16_t set_seq = request(g_board, set(fake::kFree, 12));
  drain(g_host_q, g_cap);
  ConfigValue v{};
  REQUIRE(reply(0, v));
  CHECK_EQ(v.request_seq, set_seq);
  CHECK_EQ(v.param, fake::kFree);
  CHECK_EQ(v.value, 12);
  // Two CONFIG_GETs in before either is answered: each reply names its own.
  ConfigGet g{};
  g.param = fake::kFree;
  const uint16_t free_seq = request(g_board, g);
  g.param = fake::kEffect;
  const uint16_t effect_seq = request(g_board, g);
  drain(g_host_q, g_cap);
  REQUIRE(reply(0, v));
  CHECK_EQ(v.request_seq, free_seq);
  CHECK_EQ(v.value, 12);
  REQUIRE(reply(1, v));
  CHECK_EQ(v.request_seq, effect_seq);
  CHECK_EQ(v.value, 42);
  g.param = fake::kFree;
  g.index = 1;
  CHECK(nacked(g_board, g, Error::BAD_INDEX, fake::kFree));
}

TEST_CASE("board services: CONFIG_STORE SAVE, LOAD and DEFAULTS, and their flags") {
  g_storage.erase();
  g_board.begin();
  g_board.locked = true;
  CHECK(nacked(g_board, store(ConfigAction::SAVE), Error::BAD_MODE, 77U));  // the gate first
  g_board.locked = false;
  CHECK(nacked(g_board, store(ConfigAction::LOAD), Error::STORAGE, 0));    // nothing stored
  CHECK_EQ(g_board.config().value[fake::kFree], 7);
  ConfigStore bad{};
  bad.action = 9;
  CHECK(nacked(g_board, bad, Error::BAD_VALUE, 9));
  send(g_board, set(fake::kFree, 30));
  drain(g_host_q, g_cap);
  CHECK(acked(g_board, store(ConfigAction::SAVE)));
  CHECK_EQ(g_board.status() & (status::kConfigDirty | status::kCalibrationDefaults), 0U);
  CHECK(acked(g_board, store(ConfigAction::DEFAULTS)));
  CHECK_EQ(g_board.config().value[fake::kFree], 7);
  CHECK_NE(g_board.status() & status::kConfigDirty, 0U);
  g_board.applied = 0;
  CHECK(acked(g_board, store(ConfigAction::LOAD)));
  CHECK_EQ(g_board.config().value[fake::kFree], 30);
  CHECK_EQ(g_board.status() & status::kConfigDirty, 0U);
  CHECK_EQ(g_board.applied, 1);
  g_board.begin();  // a boot finds the record
  CHECK_EQ(g_board.config().value[fake::kFree], 30);
  CHECK_EQ(g_board.status() & status::kCalibrationDefaults, 0U);
}

TEST_CASE("board services: LOAD clears CALIBRATION_DEFAULTS only where the board says so") {
  g_storage.erase();
  g_storage_keeps.erase();
  g_keeps.begin();
  g_board.begin();
  CHECK(g_keeps.defaults_flag());
  CHECK(g_board.defaults_flag());
  fake::Config c{};
  fake::config_defaults(c);
  fake::config_save(g_storage_keeps, c);  // a record appears behind the boards' backs
  fake::config_save(g_storage, c);
  CHECK(acked(g_keeps, store(ConfigAction::LOAD)));
  CHECK(acked(g_board, store(ConfigAction::LOAD)));
  CHECK(g_keeps.defaults_flag());
  CHECK_FALSE(g_board.defaults_flag());
}

TEST_CASE("board services: STATS_GET carries the port's link counters, the loop figures and the status") {
  g_storage.erase();
  g_board.begin();
  g_board.set_rx_lost(Port::TWIN, 5);
  const uint8_t junk[] = {1, 2, 3, 0};
  g_board.on_twin_bytes(junk, sizeof junk, 10);
  StatsGet g{};
  g.port = 2;
  CHECK(nacked(g_board, g, Error::BAD_VALUE, 2));
  g.port = static_cast<uint8_t>(Port::TWIN);
  const uint16_t stats_seq = request(g_board, g);
  drain(g_host_q, g_cap);
  Stats s{};
  REQUIRE(reply(0, s));
  CHECK_EQ(s.request_seq, stats_seq);
  CHECK_EQ(s.port, static_cast<uint8_t>(Port::TWIN));
  CHECK_EQ(s.rx_bytes, 4U);
  CHECK_EQ(s.rx_frames, 0U);
  CHECK_EQ(s.rx_lost, 5U);
  CHECK_EQ(s.uptime_us, 1000U);
  CHECK_EQ(s.loop_hz, 321U);
  CHECK_EQ(s.status, g_board.status());
  const uint32_t sent = g_host_q.frames();
  g.port = static_cast<uint8_t>(Port::HOST);
  send(g_board, g);
  drain(g_host_q, g_cap);
  REQUIRE(reply(0, s));
  CHECK_EQ(s.rx_frames, 3U);    // the two STATS_GET before and this one
  CHECK_EQ(s.tx_frames, sent);  // counted before this STATS is queued
}

TEST_CASE("board services: FAULT_CLEAR, the app's own requests, the rest, and the twin port") {
  g_storage.erase();
  g_board.begin();
  FaultClear c{};
  c.mask = static_cast<uint16_t>(1U << static_cast<unsigned>(FaultCode::CALIBRATION_DEFAULTS));
  CHECK(acked(g_board, c));
  CHECK_FALSE(g_board.defaults_flag());
  CHECK_EQ(g_board.cleared_mask, c.mask);
  g_board.own_requests = 0;
  SetMode m{};
  CHECK(acked(g_board, m));
  CHECK_EQ(g_board.own_requests, 1);
  CHECK(nacked(g_board, Pong{}, Error::UNKNOWN_MESSAGE, Pong::kId));
  // A request on the twin link is counted and not answered.
  uint8_t wire[kMaxWireFrame];
  const size_t n = encode_message(Hello{kProtocolVersion, kSchemaHash}, 1, wire, sizeof wire);
  g_board.on_twin_bytes(wire, n, 1000);
  CHECK(g_host_q.empty());
  CHECK(g_twin_q.empty());
}

// Pieces of the virtual DeltaHand (firmware/sim/deltahand) on their own: the motor
// checker, the file storage, the UART wire. Built into tilde_tests_deltahand_sim by
// firmware/sim/deltahand/CMakeLists.txt (it needs the harness's own sources).
#include <doctest/doctest.h>

#include <stdio.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "board.hpp"
#include "file_storage.hpp"
#include "motor_checker.hpp"
#include "uart_wire.hpp"

using namespace tilde;

namespace {

struct Sink final : control::MotorOutput {
  int writes = 0;
  uint8_t down = 0;
  void write(const control::MotorCommand&) override { ++writes; }
  bool flush_step() override { return false; }
  bool flush_pending() const override { return false; }
  uint8_t boards_down() const override { return down; }
};

uint64_t fixed_clock(void*) { return 1234000; }

control::MotorCommand command(proto::Mode mode, int16_t target) {
  control::MotorCommand m{};
  m.mode = mode;
  m.enabled = 0x0FFF;
  for (int16_t& t : m.target_um) {
    t = target;
  }
  return m;
}

std::string temp_path(const char* tag) {
  return std::string("/tmp/tilde_dh_test_") + tag + "_" + std::to_string(static_cast<long>(getpid()));
}

}  // namespace

TEST_CASE("motor checker: limits, slew, effort and disabled joints") {
  deltahand::Config c;
  deltahand::config_defaults(c);  // limits 1000..19000, slew 50000 um/s at 250 Hz: 200 um per step
  Sink sink;
  sim::MotorChecker k(&fixed_clock, nullptr);
  k.attach(&sink, &c);

  control::MotorCommand m = command(proto::Mode::POSITION, 10000);
  k.write(m);
  m.target_um[3] = 10202;  // 200 + 2 um of rounding: fine
  k.write(m);
  CHECK(k.violations() == 0);
  CHECK(k.first() == "none");
  m.target_um[3] = 10405;  // 203
  k.write(m);
  CHECK(k.violations() == 1);
  CHECK(k.first() == "t_1234us_j3_slew_step_203_above_202");

  m = command(proto::Mode::TWIN, 10000);  // a mode change: no slew check
  m.target_um[4] = 19001;                 // but the limit holds
  k.write(m);
  CHECK(k.violations() == 2);

  m = command(proto::Mode::TWIN, 10000);
  m.target_um[4] = 19001;
  m.effort[5] = 5;
  m.enabled = static_cast<uint16_t>(0x0FFF & ~(1U << 5));  // effort on a disabled joint
  k.write(m);
  CHECK(k.violations() == 4);  // the limit again, and the disabled joint

  m = command(proto::Mode::IDLE, 25000);  // targets are not checked in IDLE, efforts are
  k.write(m);
  CHECK(k.violations() == 4);
  m.effort[0] = -1;
  k.write(m);
  CHECK(k.violations() == 5);

  c.max_effort[6] = 300;  // the configuration is read at every write
  m = command(proto::Mode::POSITION, 10000);
  m.effort[6] = -301;
  k.write(m);
  CHECK(k.violations() == 6);
  CHECK(k.commands() == 8);
  CHECK(sink.writes == 8);  // everything is forwarded
  CHECK(k.first() == "t_1234us_j3_slew_step_203_above_202");  // the first one is kept
}

TEST_CASE("motor checker: no effort while a motor board is down; the slew check restarts after") {
  deltahand::Config c;
  deltahand::config_defaults(c);
  Sink sink;
  sim::MotorChecker k(&fixed_clock, nullptr);
  k.attach(&sink, &c);
  control::MotorCommand m = command(proto::Mode::POSITION, 10000);
  k.write(m);
  sink.down = 0x2;
  m.effort[7] = 1;
  k.write(m);
  CHECK(k.violations() == 1);
  CHECK(k.first() == "t_1234us_j7_effort_1_motor_board_down_0");
  m.effort[7] = 0;
  m.target_um[0] = 12000;  // held off: targets are not slew-checked
  k.write(m);
  sink.down = 0;
  m.target_um[0] = 9000;  // resumed from the measured position: a new start
  k.write(m);
  CHECK(k.violations() == 1);
  m.target_um[0] = 9300;  // then slewed again
  k.write(m);
  CHECK(k.violations() == 2);
  CHECK(k.boards_down() == 0);
}

TEST_CASE("file storage: erased when new, written through, read back by a new instance") {
  const std::string path = temp_path("storage");
  unlink(path.c_str());
  {
    sim::FileStorage s(path);
    CHECK(s.started_blank());
    uint8_t b[4] = {};
    CHECK(s.read(10, b, 4));
    CHECK(b[0] == 0xFF);
    const uint8_t w[3] = {1, 2, 3};
    CHECK(s.write(4094, w, 2));
    CHECK_FALSE(s.write(4095, w, 2));  // past the end
    CHECK(s.write(7, w, 3));
  }
  sim::FileStorage again(path);
  CHECK_FALSE(again.started_blank());
  uint8_t b[3] = {};
  CHECK(again.read(7, b, 3));
  CHECK(b[2] == 3);
  CHECK(again.read(4094, b, 2));
  CHECK(b[1] == 2);
  FILE* f = fopen(path.c_str(), "rb");
  REQUIRE(f != nullptr);
  fseek(f, 0, SEEK_END);
  CHECK(ftell(f) == 4096);
  fclose(f);
  unlink(path.c_str());
}

TEST_CASE("uart wire: one frame per byte, back to back, at the stop bit") {
  sim::UartWire w(2000000);  // 10 bits at 2 Mbaud: 5 us
  CHECK(w.frame_ns() == 5000);
  const uint8_t d[3] = {0xA0, 0xA1, 0xA2};
  w.send(d, 3, 100000);
  w.send(d, 1, 101000);  // queued behind the others
  std::vector<uint64_t> stops;
  w.deliver(114999, [&](const sim::UartWire::Byte& b) { stops.push_back(b.stop_ns); });
  CHECK(stops == std::vector<uint64_t>{105000, 110000});
  w.deliver(200000, [&](const sim::UartWire::Byte& b) { stops.push_back(b.stop_ns); });
  CHECK(stops == std::vector<uint64_t>{105000, 110000, 115000, 120000});
  w.send(d, 1, 300000);  // an idle wire starts at once
  w.deliver(305000, [&](const sim::UartWire::Byte& b) { stops.push_back(b.stop_ns); });
  CHECK(stops.back() == 305000);
}

TEST_CASE("board: boots, idles in lockstep time and reads the plants through the real drivers") {
  sim::Trace trace;
  sim::BoardOptions o;
  o.plant.pot_noise_v = 0.0;
  sim::Board b(o, trace);
  b.power_on();
  b.run_until(200000000ULL);  // 200 ms
  CHECK(b.now_ns() >= 200000000ULL);
  CHECK(b.now_ns() < 200000000ULL + 1000000ULL);
  CHECK(b.app().control_steps() > 45);
  CHECK(b.checker().commands() > 45);
  CHECK(b.checker().violations() == 0);
  // The firmware's reading of every joint is the plant's 10 mm, to the ADS1015's count.
  const int16_t* pos = b.app().controller().position_um();
  for (uint8_t j = 0; j < sim::Board::kJoints; ++j) {
    CHECK(pos[j] >= 10000 - 12);
    CHECK(pos[j] <= 10000 + 12);
    CHECK(b.drive(j) == 0.0);
  }
  b.plant(4).place(3.0);
  b.run_until(220000000ULL);
  CHECK(b.app().controller().position_um()[4] == doctest::Approx(3000).epsilon(0.005));
}

TEST_CASE("board: host bytes given in pieces are all read, in order, 128 a pass") {
  sim::Trace trace;
  sim::BoardOptions o;
  sim::Board b(o, trace);
  b.power_on();
  // 4000 PINGs (80 kB) in pieces of 7..607 bytes, each followed by 0.4 ms (about 300
  // bytes read): the reader is sometimes behind, sometimes through, so pieces come in
  // while earlier ones are half read and the buffer is compacted under the reader.
  std::vector<uint8_t> wire;
  for (uint32_t k = 0; k < 4000U; ++k) {
    uint8_t f[proto::kMaxWireFrame];
    const size_t n = proto::encode_message(proto::Ping{k, 0}, static_cast<uint16_t>(k), f, sizeof f);
    wire.insert(wire.end(), f, f + n);
  }
  size_t given = 0;
  size_t piece = 7;
  uint64_t t = b.now_ns();
  while (given < wire.size()) {
    const size_t n = wire.size() - given < piece ? wire.size() - given : piece;
    b.host_input(wire.data() + given, n);
    given += n;
    piece = piece * 3U % 601U + 7U;
    t += 400000;
    b.run_until(t);
    CHECK(b.counters().host_rx + b.host_input_pending() == given);
  }
  for (int i = 0; i < 100 && b.host_input_pending() > 0U; ++i) {
    t += 1000000;
    b.run_until(t);
  }
  CHECK(b.counters().host_rx == wire.size());
  CHECK(b.counters().passes >= wire.size() / o.read_chunk);
  // Every PING answered, in order.
  proto::StreamDecoder d;
  const std::vector<uint8_t>& out = b.host_output();
  uint32_t next = 0;
  size_t off = 0;
  while (off < out.size()) {
    proto::FrameView f;
    bool got = false;
    off += d.feed(out.data() + off, out.size() - off, f, got);
    proto::Pong p{};
    if (got && f.id == proto::Pong::kId && proto::unpack(f.payload, f.len, p)) {
      CHECK(p.token == next);
      CHECK(p.request_seq == static_cast<uint16_t>(next));  // PING k went out with seq k
      ++next;
    }
  }
  CHECK(next == 4000U);
  CHECK(d.counters().errors() == 0U);
}

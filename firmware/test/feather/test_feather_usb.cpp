// The Feather's host link through the SAMD core's USB Serial as it really behaves:
// write() returning (size_t)-1, 0 or a part, a host that stops reading, a cable
// pulled mid-frame. The host's bytes go through the project's frame decoder.
#include <Arduino.h>

#include "check.hpp"
#include "feather/rig.hpp"

using feather_test::Decoded;
using feather_test::Frame;
using feather_test::Rig;
using fake::WriteResult;
using tilde::proto::JointState;
using tilde::proto::Stats;

namespace {

constexpr size_t kMinusOne = static_cast<size_t>(-1);

// Frames arrive in sequence order, none twice; returns the frames missing in between.
uint32_t gaps(const std::vector<Frame>& frames, uint16_t until_seq = 0xFFFF) {
  uint32_t missing = 0;
  for (size_t i = 1; i < frames.size(); ++i) {
    CHECK(frames[i].seq > frames[i - 1].seq);
    if (frames[i].seq <= until_seq && frames[i].seq > frames[i - 1].seq) {
      missing += static_cast<uint32_t>(frames[i].seq - frames[i - 1].seq - 1U);
    }
  }
  return missing;
}

bool last_stats(const Decoded& d, Stats& s, uint16_t& seq) {
  for (auto it = d.frames.rbegin(); it != d.frames.rend(); ++it) {
    if (feather_test::unpack(*it, s)) {
      seq = it->seq;
      return true;
    }
  }
  return false;
}

size_t count_returns(size_t value) {
  size_t n = 0;
  for (const fake::WriteCall& c : Serial.calls()) {
    n += c.returned == value ? 1U : 0U;
  }
  return n;
}

size_t state_frames(const Decoded& d) {
  size_t n = 0;
  JointState js;
  for (const Frame& f : d.frames) {
    n += feather_test::unpack(f, js) ? 1U : 0U;
  }
  return n;
}

}  // namespace

TEST_CASE("feather usb: write() returning -1 or 0 or a part sends every byte once") {
  Rig rig;
  rig.boot();
  rig.run_for_ms(50);
  const std::vector<uint8_t>& sink = Serial.sessions().back();
  const size_t calls0 = Serial.calls().size();

  // Refused between frames: nothing is taken, nothing lost, nothing sent again.
  REQUIRE(rig.run_until([&] { return !Serial.taken().empty() && Serial.taken().back() == 0U; }, 100));
  for (const WriteResult r : {WriteResult{WriteResult::MINUS_ONE, 0}, WriteResult{WriteResult::MINUS_ONE, 0},
                              WriteResult{WriteResult::ZERO, 0}, WriteResult{WriteResult::MINUS_ONE, 0}}) {
    Serial.script(r);
  }
  rig.run_for_ms(30);

  // Parts: exactly what was taken leaves the queue.
  for (const WriteResult r : {WriteResult{WriteResult::PART, 5}, WriteResult{WriteResult::PART, 1},
                              WriteResult{WriteResult::ZERO, 0}, WriteResult{WriteResult::PART, 20}}) {
    Serial.script(r);
  }
  rig.run_for_ms(30);

  // -1 in mid-frame (the bus reset of a replug): the rest of that frame is dropped up
  // to its delimiter, which goes out next; the frames behind it follow whole.
  const std::vector<uint8_t>& taken = Serial.taken();
  REQUIRE(rig.run_until([&] { return !taken.empty() && taken.back() != 0U; }, 100));
  const size_t cut_at = taken.size();
  Serial.script(WriteResult{WriteResult::MINUS_ONE, 0});
  Serial.script(WriteResult{WriteResult::MINUS_ONE, 0});
  rig.run_for_ms(50);
  REQUIRE(taken.size() > cut_at);
  CHECK_EQ(taken[cut_at], 0U);
  CHECK(sink == taken);  // the host got all of it

  CHECK_EQ(count_returns(kMinusOne), 5U);
  CHECK_GT(Serial.calls().size(), calls0 + 10U);
  const Decoded d = rig.host();
  CHECK_EQ(d.counters.errors(), 1U);  // the cut frame, and nothing else
  CHECK_EQ(gaps(d.frames), 1U);
  CHECK_GE(state_frames(d), 35U);  // 250 Hz for 160 ms and more
}

TEST_CASE("feather usb: unplugged mid-frame then replugged: the host gets whole new frames only") {
  Rig rig;
  rig.boot();
  rig.run_for_ms(200);
  REQUIRE(rig.run_until(
      [&] { return !Serial.sessions()[0].empty() && Serial.sessions()[0].back() != 0U; }, 100));
  Serial.unplug();  // the host stops taking packets; the board cannot tell
  rig.run_for_ms(1000);
  Serial.replug(50000000ULL);  // bus reset, configured 50 ms later, the port opened
  rig.run_for_ms(1000);
  const uint16_t get_seq = rig.stats_get();
  rig.run_for_ms(50);

  CHECK_GT(count_returns(kMinusOne), 0U);  // write() said -1 while re-enumerating
  CHECK_EQ(Serial.timeouts(), 0U);         // and never spun on the IN bank
  CHECK_LT(rig.max_loop_ns(), 1000000U);   // loop() never blocked
  const Decoded before = rig.host(0);
  const Decoded after = rig.host(1);
  CHECK_EQ(after.counters.errors(), 0U);  // whole, valid frames only: no stale bytes
  REQUIRE_FALSE(before.frames.empty());
  REQUIRE_GT(after.frames.size(), 200U);
  CHECK_GT(after.frames.front().seq, before.frames.back().seq);  // none repeated
  Stats s{};
  uint16_t stats_seq = 0;
  REQUIRE(last_stats(after, s, stats_seq));
  CHECK_EQ(s.request_seq, get_seq);
  CHECK_GT(s.tx_dropped, 0U);  // the queue dropped whole frames while nobody read
  CHECK_EQ(s.loop_overruns, 0U);
  gaps(after.frames);
}

TEST_CASE("feather usb: a host not reading for seconds costs whole frames and never the loop rate") {
  // Start 1.5 s before micros() wraps (32 bits on the M0): the wrap falls in the stall.
  const uint64_t wrap_ns = (1ULL << 32U) * 1000ULL;
  Rig rig(wrap_ns - 1500000000ULL);
  rig.boot();
  rig.run_for_ms(500);

  // The host application stops reading (its tty is full): packets wait in the bank.
  const uint64_t conv0 = rig.adc_conversions();
  Serial.set_host_reading(false);
  rig.run_for_ms(3000);
  CHECK_GE(rig.adc_conversions() - conv0, 8820U);  // >= 98 % of 3 s x 250 Hz x 12
  Serial.set_host_reading(true);
  rig.run_for_ms(200);

  // Then it closes the port for two seconds (write() returns 0) and opens it again.
  Serial.close_port();
  rig.run_for_ms(2000);
  Serial.open_port();
  rig.run_for_ms(300);
  rig.stats_get();
  rig.run_for_ms(50);

  CHECK_EQ(Serial.timeouts(), 0U);
  CHECK_GT(count_returns(0), 0U);
  CHECK_LT(rig.max_loop_ns(), 1000000U);
  const Decoded first = rig.host(0);
  CHECK_EQ(first.counters.errors(), 0U);
  gaps(first.frames);
  const Decoded reopened = rig.host(1);
  // A packet queued as the port closed reaches the next opener: at most one partial
  // frame at the very start, then whole frames.
  CHECK_LE(reopened.counters.errors(), 1U);
  REQUIRE_FALSE(reopened.frames.empty());
  CHECK_GT(reopened.frames.front().seq, first.frames.back().seq);
  Stats s{};
  uint16_t stats_seq = 0;
  REQUIRE(last_stats(reopened, s, stats_seq));
  CHECK_EQ(s.loop_overruns, 0U);
  CHECK_GE(s.loop_hz, 249U);
  CHECK_LE(s.loop_hz, 251U);
  // Every frame missing from what the host got is one the queue dropped and counted.
  const uint32_t missing = gaps(first.frames) + gaps(reopened.frames, stats_seq) +
                           static_cast<uint32_t>(reopened.frames.front().seq - first.frames.back().seq - 1U);
  CHECK_GT(s.tx_dropped, 100U);
  CHECK_LE(s.tx_dropped, missing);
  CHECK_GE(s.tx_dropped + 2U, missing);  // the partial frame and the packet lost with it
}

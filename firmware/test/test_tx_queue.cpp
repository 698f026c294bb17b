#include "check.hpp"
#include "link/tx_queue.hpp"
#include "test_util.hpp"

using tilde::TxQueue;

TEST_CASE("tx queue takes whole frames or drops and counts them") {
  TxQueue<16> q;
  const uint8_t a[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  CHECK(q.push(a, 10));
  CHECK_EQ(q.size(), 10U);
  CHECK_FALSE(q.push(a, 6));  // 5 free (capacity 15): the frame is dropped whole
  CHECK_EQ(q.size(), 10U);
  CHECK_EQ(q.dropped(), 1U);
  CHECK_EQ(q.frames(), 1U);
  CHECK(q.push(a, 5));
  CHECK_EQ(q.free_space(), 0U);
  CHECK_EQ(q.pop(), 1U);
  CHECK_EQ(q.size(), 14U);
}

TEST_CASE("tx queue drains in order across the wrap") {
  TxQueue<8> q;
  uint8_t next = 0;
  uint8_t expect = 0;
  for (int round = 0; round < 50; ++round) {
    uint8_t f[3] = {next, static_cast<uint8_t>(next + 1U), static_cast<uint8_t>(next + 2U)};
    if (q.push(f, 3)) {
      next = static_cast<uint8_t>(next + 3U);
    }
    const uint8_t* p = nullptr;
    size_t n = q.peek(p);
    if (n > 2U) {
      n = 2U;  // drain slower than we fill, to force drops and wraps
    }
    for (size_t i = 0; i < n; ++i) {
      CHECK_EQ(p[i], expect);
      expect = static_cast<uint8_t>(expect + 1U);
    }
    q.consume(n);
  }
  CHECK_GT(q.dropped(), 0U);
}

TEST_CASE("tx queue with byte indices wraps at 256 and pops byte by byte") {
  static TxQueue<256> q;
  uint8_t frame[100];
  uint8_t next = 0;
  uint8_t expect = 0;
  test_util::FirstFail pushed, refused, order;
  for (int round = 0; round < 30; ++round) {
    for (uint8_t& b : frame) {
      b = next++;
    }
    pushed.note(q.push(frame, sizeof frame), round);
    refused.note(!q.push(frame, 200), round);
    long i = 0;
    while (!q.empty()) {
      order.note(q.pop() == expect, round, i++);
      ++expect;
    }
  }
  CHECK_EQ(pushed.at, -1L);
  CHECK_EQ(refused.at, -1L);
  CHECK_EQ(order.at, -1L);
  CHECK_EQ(q.frames(), 30U);
  CHECK_EQ(q.dropped(), 30U);
}

TEST_CASE("tx queue refuses to consume more than it holds") {
  TxQueue<16> q;
  const uint8_t a[6] = {1, 2, 3, 4, 5, 6};
  REQUIRE(q.push(a, 6));
  // What a core's write() returns on failure, as size_t: (size_t)-1.
  CHECK_FALSE(q.consume(static_cast<size_t>(-1)));
  CHECK_FALSE(q.consume(7));
  CHECK_EQ(q.size(), 6U);
  const uint8_t* p = nullptr;
  REQUIRE(q.peek(p) == 6U);
  CHECK_EQ(p[0], 1U);  // the read position did not move back
  CHECK(q.consume(0));
  CHECK(q.consume(2));
  CHECK_EQ(q.pop(), 3U);
  CHECK(q.consume(q.size()));
  CHECK(q.empty());
  CHECK_FALSE(q.consume(1));
  CHECK(q.empty());
}

// Native decode rate of JOINT_STATE frames from one byte stream.
#include <stdio.h>

#include <chrono>
#include <vector>

#include "protocol/frame.hpp"

using namespace tilde::proto;

int main() {
  constexpr size_t kFrames = 20000;
  std::vector<uint8_t> stream;
  stream.reserve(kFrames * kMaxWireFrame);
  for (size_t k = 0; k < kFrames; ++k) {
    JointState m{};
    m.mcu_time_us = static_cast<uint32_t>(k * 1000U);
    for (size_t i = 0; i < kJoints; ++i) {
      m.position_um[i] = static_cast<int16_t>(1000 + static_cast<int>((k * 13U + i * 1500U) % 18000U));
      m.target_um[i] = static_cast<int16_t>(m.position_um[i] + 7);
      m.effort[i] = static_cast<int16_t>(static_cast<int>(k % 2000U) - 1000);
    }
    m.mode = 1;
    uint8_t wire[kMaxWireFrame];
    const size_t n = encode_message(m, static_cast<uint16_t>(k), wire, sizeof wire);
    stream.insert(stream.end(), wire, wire + n);
  }
  volatile int64_t sink = 0;
  size_t decoded = 0;
  const int reps = 50;
  const auto t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < reps; ++r) {
    StreamDecoder d;
    size_t off = 0;
    while (off < stream.size()) {
      FrameView f;
      bool got = false;
      off += d.feed(stream.data() + off, stream.size() - off, f, got);
      if (got) {
        JointState m;
        if (unpack(f.payload, f.len, m)) {
          sink = sink + m.position_um[3];
          ++decoded;
        }
      }
    }
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (decoded != kFrames * reps) {
    fprintf(stderr, "decoded %zu of %zu frames\n", decoded, kFrames * static_cast<size_t>(reps));
    return 1;
  }
  printf("BENCH protocol.cpp_decode_fps %.0f frames/s\n", static_cast<double>(decoded) / s);
  printf("BENCH protocol.cpp_decode_mbps %.1f MB/s\n", static_cast<double>(stream.size()) * reps / s / 1e6);
  return 0;
}

// The Feather board layer under test: the real firmware/deltahand_feather/main.cpp
// (setup() and loop()) on the fake SAMD core (firmware/test/fake_arduino), its Wire
// bus carrying register-level models of the three ADS1015s and three PCA9685 motor
// wings, whose motors move actuator plants that the ADCs read back. The host end
// of USB is the fake Serial; frames are decoded with the project's own decoder.
//
// main.cpp's objects are globals built once per process, so one test case boots one
// board: ctest runs every case in a process of its own.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <vector>

#include "models/actuator_plant.hpp"
#include "models/ads1015_model.hpp"
#include "models/pca9685_model.hpp"
#include "protocol/frame.hpp"
#include "protocol/messages.gen.hpp"

void setup();
void loop();

namespace feather_test {

struct Frame {
  uint8_t id;
  uint16_t seq;
  std::vector<uint8_t> payload;
};

struct Decoded {
  std::vector<Frame> frames;
  tilde::proto::DecodeCounters counters;
};

Decoded decode(const std::vector<uint8_t>& bytes);

template <typename M>
bool unpack(const Frame& f, M& m) {
  return f.id == M::kId && tilde::proto::unpack(f.payload.data(), f.payload.size(), m);
}

class Rig {
 public:
  // The fake clock starts at start_ns; every loop() costs loop_ns of CPU on top of
  // what the fakes charge (bus time, USB waits).
  explicit Rig(uint64_t start_ns = 1000000000ULL, uint64_t loop_ns = 20000);
  ~Rig();
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  void boot();  // setup()
  void step();  // one loop()
  void run_for_ms(double ms);
  // Runs until pred() or the time is up; returns pred().
  template <typename Pred>
  bool run_until(Pred pred, double max_ms) {
    const uint64_t end = now_ns() + static_cast<uint64_t>(max_ms * 1e6);
    while (!pred()) {
      if (now_ns() >= end) {
        return false;
      }
      step();
    }
    return true;
  }

  // Returns the frame's seq, which the reply names.
  template <typename M>
  uint16_t send(const M& m) {
    uint8_t wire[tilde::proto::kMaxWireFrame];
    const uint16_t seq = host_seq_++;
    const size_t n = tilde::proto::encode_message(m, seq, wire, sizeof wire);
    host_send(wire, n);
    return seq;
  }
  void host_send(const uint8_t* data, size_t n);
  void set_mode(tilde::proto::Mode m);
  void set_targets_um(int16_t um);
  void fault_clear(uint16_t mask);
  uint16_t stats_get();  // the request's seq

  // The host's bytes of one USB session decoded (the last session by default).
  Decoded host(size_t session = SIZE_MAX) const;

  uint64_t now_ns() const;
  // The longest loop() call so far, and how many calls there were.
  uint64_t max_loop_ns() const { return max_loop_ns_; }
  uint64_t loops() const { return loops_; }

  tilde::sim::Ads1015Model& adc(uint8_t chip) { return ads_[chip]; }
  tilde::sim::Pca9685Model& pca(uint8_t board) { return pca_[board]; }
  tilde::sim::ActuatorPlant& plant(uint8_t joint) { return plants_[joint]; }
  // Joint j's motor drive, -1..1, as its wing's TB6612 outputs it.
  double drive(uint8_t joint) const;
  // Steps in which a motor pushed a joint further past its target limits (0.5 mm
  // margin), counted by step() on the default limits.
  uint64_t limit_violations() const { return limit_violations_; }
  uint64_t adc_conversions() const;

 private:
  static void hook(void* ctx, bool after);
  double wiper(uint8_t chip, uint8_t input, uint64_t t_ns);
  void advance_plants(uint64_t t_ns);
  void check_limits();

  uint64_t t0_ns_;
  uint64_t loop_ns_;
  std::vector<tilde::sim::ActuatorPlant> plants_;
  std::vector<tilde::sim::Ads1015Model> ads_;
  std::vector<tilde::sim::Pca9685Model> pca_;
  double drive_[tilde::proto::kJoints] = {};
  uint16_t host_seq_ = 1;
  uint64_t max_loop_ns_ = 0;
  uint64_t loops_ = 0;
  uint64_t limit_violations_ = 0;
};

}  // namespace feather_test

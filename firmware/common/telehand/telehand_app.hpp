// The TeleHand's behaviour, independent of the board: it conditions and calibrates
// scans, schedules the SLIDERS stream and the twin SET_TARGETS stream, answers the
// host, and keeps the counters STATS reports. The Mega's main loop only moves bytes
// and scans in and out of it, so all of this is tested natively.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "link/tx_queue.hpp"
#include "protocol/frame.hpp"
#include "sampling/slider_filter.hpp"
#include "services/board_services.hpp"
#include "storage/storage.hpp"
#include "telehand/telehand_config.hpp"

namespace tilde {
namespace telehand {

// One full scan from the sampler: averaged counts in slider order.
struct Scan {
  uint32_t t_us;  // MCU time of the scan's start
  uint16_t raw[kSliders];
};

// Loop timing measured by the board, reported in STATS.
struct Timing {
  uint16_t loop_hz;
  uint16_t jitter_us;
  uint32_t overruns;
  uint16_t idle_permille;
};

constexpr uint16_t kQueue = 256;
using Queue = TxQueue<kQueue>;

class App;
using Services = services::BoardServices<App, Config, Queue, Queue>;

// HELLO, PING, CONFIG_*, STATS_GET and FAULT_CLEAR are the board services'
// (services/board_services.hpp); the app keeps the sliders, the streams and the twin
// forwarding.
class App : public Services {
 public:
  // The transmit queues belong to the board (its UART interrupts drain them).
  App(Storage& storage, Queue& host_tx, Queue& twin_tx);

  // Boots: resets all runtime state, loads the stored configuration (falling back to
  // defaults and flagging it) and the board id; `entropy` seeds a new id when none is
  // stored yet. Calling it again is a reset.
  void begin(uint32_t entropy);

  // A finished scan: filter, calibrate, and queue the twin frame if one is due. A due
  // SLIDERS frame is only noted: poll() builds it, so the latency-critical twin frame
  // of the next scan never waits behind the host stream.
  void on_scan(const Scan& scan);
  // Background work (the pending SLIDERS frame). Returns true if it did something.
  bool poll();

  // True once after a change the sampler must apply (rate, oversampling, pins).
  bool take_sampler_change();

  Queue& host_tx() { return host_.queue(); }
  Queue& twin_tx() { return twin_tx_; }
  uint16_t status() const;
  void set_timing(const Timing& t) { timing_ = t; }
  // The last calibrated joint values (joint order), for tests.
  const int16_t* joint_um() const { return joint_um_; }

 private:
  friend Services;
  // The board services' interface (see there).
  static proto::BoardKind kind() { return proto::BoardKind::TELEHAND; }
  const services::Uid& uid() const { return uid_; }
  uint32_t capabilities() const;
  // The TeleHand reports IDLE, or TWIN while forwarding.
  proto::Mode mode() const { return config_.twin_enable != 0U ? proto::Mode::TWIN : proto::Mode::IDLE; }
  void apply_config();
  void loop_stats(proto::Stats& s) const;
  bool request(const proto::FrameView& f, uint32_t now_us);
  proto::Error store_gate(uint8_t action, uint16_t& detail) const;

  bool same_pins() const;
  void compute_joints();

  // Everything the per-scan loops touch, one compact record per slider, walked with a
  // pointer: on the AVR a field more than 63 bytes from its pointer costs an address
  // computation on every access, and this is the hot path.
  struct SliderPath {
    SliderFilter filter;
    uint16_t filtered;   // conditioned counts
    uint16_t base;       // lower raw end of the calibrated span
    uint16_t span;
    uint16_t scale_hi;   // um per count: Q16 split in halves, or Q8 in scale_lo when q8
    uint16_t scale_lo;
    uint8_t q8;
    uint8_t flip;        // joint = stroke - distance (endpoints high-to-low XOR inverted)
    uint8_t joint;       // joint this slider drives
  };
  SliderPath path_[kSliders];
  int16_t joint_um_[kSliders] = {};
  bool sliders_pending_ = false;
  proto::Sliders sliders_;  // the pending frame's content, from its own scan
  uint16_t sliders_phase_ = 0;
  uint16_t twin_phase_ = 0;
  uint16_t twin_seq_ = 0;
  bool sampler_changed_ = true;
  // What the sampler runs with, so only changes to these re-arm it.
  bool sampler_applied_ = false;
  uint16_t applied_scan_hz_ = 0;
  uint8_t applied_oversample_ = 0;
  uint16_t applied_adc_khz_ = 0;
  uint8_t applied_pins_[kSliders] = {};
  uint8_t uid_[16] = {};
  Timing timing_ = {};
};

}  // namespace telehand
}  // namespace tilde

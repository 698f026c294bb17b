#include "telehand/telehand_app.hpp"

#include "storage/record.hpp"

namespace tilde {
namespace telehand {

using proto::Error;
using proto::FrameView;

App::App(Storage& storage, Queue& host_tx, Queue& twin_tx) : Services(storage, host_tx, twin_tx), path_() {}

void App::begin(uint32_t entropy) {
  // Boot: every piece of runtime state starts afresh (begin() may run again).
  boot_links();
  sliders_phase_ = 0;
  twin_phase_ = 0;
  sliders_pending_ = false;
  twin_seq_ = 0;
  timing_ = Timing();
  for (size_t i = 0; i < kSliders; ++i) {
    path_[i].filter = SliderFilter();
    path_[i].filtered = 0;
    joint_um_[i] = 0;
  }
  boot_config();
  if (record_load(storage_, kUidAddr, kUidMagic, 1, uid_, sizeof uid_) != RecordStatus::OK) {
    uint32_t x = entropy != 0U ? entropy : static_cast<uint32_t>(0x2545F491UL);
    for (uint8_t& b : uid_) {
      x ^= x << 13U;
      x ^= x >> 17U;
      x ^= x << 5U;
      b = static_cast<uint8_t>(x >> 24U);
    }
    record_store(storage_, kUidAddr, kUidMagic, 1, uid_, sizeof uid_);
  }
  sampler_applied_ = false;
  apply_config();
}

void App::apply_config() {
  const bool sampler = !sampler_applied_ || applied_scan_hz_ != config_.scan_hz ||
                       applied_oversample_ != config_.oversample || applied_adc_khz_ != config_.adc_clock_khz ||
                       !same_pins();
  for (size_t i = 0; i < kSliders; ++i) {
    SliderPath& sp = path_[i];
    sp.filter.configure(config_.filter_cutoff_hz, config_.scan_hz, config_.deadband_counts);
    const uint16_t lo = config_.raw_min[i];
    const uint16_t hi = config_.raw_max[i];
    const uint16_t span = lo < hi ? static_cast<uint16_t>(hi - lo) : static_cast<uint16_t>(lo - hi);
    // um per count: Q8 in 16 bits where it fits (spans >= 79 counts), else Q16 split in
    // two 16-bit halves; either way 16x16->32 multiplies only, no division, within 2 um.
    const uint32_t q16 = (static_cast<uint32_t>(kStrokeUm) * 65536U + span / 2U) / (span == 0U ? 1U : span);
    const uint32_t q8 = (q16 + 128U) >> 8U;
    if (q8 <= 0xFFFFU) {
      sp.q8 = 1;
      sp.scale_hi = 0;
      sp.scale_lo = static_cast<uint16_t>(q8);
    } else {
      sp.q8 = 0;
      sp.scale_hi = static_cast<uint16_t>(q16 >> 16U);
      sp.scale_lo = static_cast<uint16_t>(q16 & 0xFFFFU);
    }
    sp.base = lo < hi ? lo : hi;
    sp.span = span;
    sp.flip = static_cast<uint8_t>((lo > hi ? 1U : 0U) ^ (config_.invert[i] != 0U ? 1U : 0U));
    sp.joint = config_.joint_map[i] < kSliders ? config_.joint_map[i] : static_cast<uint8_t>(i);
  }
  if (sampler) {
    applied_scan_hz_ = config_.scan_hz;
    applied_oversample_ = config_.oversample;
    applied_adc_khz_ = config_.adc_clock_khz;
    for (size_t i = 0; i < kSliders; ++i) {
      applied_pins_[i] = config_.pin[i];
    }
    sampler_applied_ = true;
    sampler_changed_ = true;
  }
}

bool App::same_pins() const {
  for (size_t i = 0; i < kSliders; ++i) {
    if (applied_pins_[i] != config_.pin[i]) {
      return false;
    }
  }
  return true;
}

bool App::take_sampler_change() {
  const bool c = sampler_changed_;
  sampler_changed_ = false;
  return c;
}

uint16_t App::status() const {
  uint16_t s = config_status();
  if (config_.twin_enable != 0U) {
    s = static_cast<uint16_t>(s | proto::status::kTwinEnabled);
  }
  return s;
}

uint32_t App::capabilities() const {
  return proto::capability::kSliders | proto::capability::kTwinSource | proto::capability::kPersistentConfig;
}

void App::compute_joints() {
  SliderPath* sp = path_;
  for (size_t i = 0; i < kSliders; ++i, ++sp) {
    // Distance from the span's lower end, clamped to the span: 16-bit only.
    const uint16_t above = sp->filtered > sp->base ? static_cast<uint16_t>(sp->filtered - sp->base) : 0U;
    const uint16_t d = above < sp->span ? above : sp->span;
    // Spans of 79 counts or more (every real calibration) fit the scale in Q8 and take
    // one 16x16 multiply; narrower ones use the Q16 scale split in two halves.
    uint32_t um = sp->q8 != 0U
                      ? (static_cast<uint32_t>(d) * sp->scale_lo + 128U) >> 8U
                      : static_cast<uint32_t>(d) * sp->scale_hi +
                            ((static_cast<uint32_t>(d) * sp->scale_lo + 32768U) >> 16U);
    const uint16_t u = um > static_cast<uint32_t>(kStrokeUm) ? static_cast<uint16_t>(kStrokeUm) : static_cast<uint16_t>(um);
    joint_um_[sp->joint] = static_cast<int16_t>(sp->flip != 0U ? static_cast<uint16_t>(kStrokeUm - u) : u);
  }
}

void App::on_scan(const Scan& scan) {
  // A SLIDERS frame still waiting (the loop was busy, e.g. decoding a burst of input)
  // goes out now rather than be overwritten: late, never lost.
  poll();
  SliderPath* sp = path_;
  for (size_t i = 0; i < kSliders; ++i, ++sp) {
    sp->filtered = sp->filter.update(scan.raw[i]);
  }
  // Phase accumulators: exactly `rate` frames per `scan_hz` scans, on scan boundaries.
  bool sliders_due = false;
  bool twin_due = false;
  const uint16_t sliders_hz = config_.twin_enable != 0U ? config_.sliders_twin_hz : config_.sliders_hz;
  if (sliders_hz != 0U) {
    sliders_phase_ = static_cast<uint16_t>(sliders_phase_ + sliders_hz);
    if (sliders_phase_ >= config_.scan_hz) {
      sliders_phase_ = static_cast<uint16_t>(sliders_phase_ - config_.scan_hz);
      sliders_due = true;
    }
  }
  if (config_.twin_enable != 0U) {
    twin_phase_ = static_cast<uint16_t>(twin_phase_ + config_.twin_hz);
    if (twin_phase_ >= config_.scan_hz) {
      twin_phase_ = static_cast<uint16_t>(twin_phase_ - config_.scan_hz);
      twin_due = true;
    }
  }
  if (!sliders_due && !twin_due) {
    return;
  }
  compute_joints();
  uint8_t wire[proto::kMaxWireFrame];
  if (twin_due) {
    proto::SetTargets t;
    for (size_t j = 0; j < kSliders; ++j) {
      t.target_um[j] = joint_um_[j];
    }
    const size_t n = proto::encode_message(t, twin_seq_++, wire, sizeof wire);
    twin_tx_.push(wire, n);
  }
  if (sliders_due) {
    sliders_.mcu_time_us = scan.t_us;
    for (size_t i = 0; i < kSliders; ++i) {
      sliders_.raw[i] = path_[i].filtered;
      sliders_.joint_um[i] = joint_um_[i];
    }
    sliders_.status = status();
    sliders_pending_ = true;
  }
}

bool App::poll() {
  if (!sliders_pending_) {
    return false;
  }
  sliders_pending_ = false;
  host_.send(sliders_);
  return true;
}

// ---- the requests that are the TeleHand's own ------------------------------------

bool App::request(const FrameView& f, uint32_t now_us) {
  (void)now_us;
  if (f.id != proto::SetMode::kId) {
    return false;
  }
  proto::SetMode m{};
  if (!host_.take(f, m)) {
    return true;
  }
  if (m.mode == static_cast<uint8_t>(proto::Mode::TWIN)) {
    config_.twin_enable = 1;
  } else if (m.mode == static_cast<uint8_t>(proto::Mode::IDLE) || m.mode == static_cast<uint8_t>(proto::Mode::ESTOP)) {
    config_.twin_enable = 0;
  } else {
    host_.nack(f, proto::is_valid_mode(m.mode) ? Error::BAD_MODE : Error::BAD_VALUE, m.mode);
    return true;
  }
  dirty_ = true;
  host_.ack(f);
  return true;
}

Error App::store_gate(uint8_t action, uint16_t& detail) const {
  if (action == static_cast<uint8_t>(proto::ConfigAction::SAVE) && !joint_map_valid(config_)) {
    detail = proto::param::kCalJointMap;
    return Error::BAD_VALUE;
  }
  return Error::NONE;
}

void App::loop_stats(proto::Stats& s) const {
  s.loop_hz = timing_.loop_hz;
  s.loop_jitter_us = timing_.jitter_us;
  s.loop_overruns = timing_.overruns;
  s.idle_permille = timing_.idle_permille;
}

}  // namespace telehand
}  // namespace tilde

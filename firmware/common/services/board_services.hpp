// The requests every board answers the same way, in one place: HELLO (INFO), PING,
// CONFIG_GET, CONFIG_SET, CONFIG_STORE, STATS_GET, FAULT_CLEAR, and an UNKNOWN_MESSAGE
// NACK for the rest; with the state they touch: the configuration and its two status
// flags, both links' decoders, the bytes lost before them, the host link and the twin
// queue.
//
// An app derives from BoardServices<App, Config, HostQueue, TwinQueue> (CRTP: the app's
// part of a request is a plain call resolved at compile time, since the Mega is
// CPU-bound and wants no virtual dispatch) and befriends it. What the app provides:
//
//   proto::BoardKind kind() const; const Uid& uid() const;         INFO
//   uint32_t capabilities() const; uint16_t status() const;        INFO and STATS
//   proto::Mode mode() const;                                      the schema's write_modes
//   void apply_config();                                           the config changed
//   void loop_stats(proto::Stats& s);                              STATS' loop figures
//
// and, where its board differs from these defaults (the base's are used otherwise):
//
//   void frame(f, port, now_us);        every decoded frame; default: the host's are
//                                       requests (serve()), the twin's only counted
//   bool request(f, now_us);            a request of its own (SET_MODE); false: unknown
//   proto::Error config_gate(param);    may CONFIG_SET write it now, past write_modes (NACK detail: param)
//   proto::Error config_effect(param, now_us);  after a write took (NACK detail: param)
//   proto::Error store_gate(action, detail);    may CONFIG_STORE do it now
//   void faults_cleared(mask);          FAULT_CLEAR's own part
//   kLoadClearsDefaults                 whether LOAD clears CALIBRATION_DEFAULTS
//
// The config itself goes through the board's free functions, found by the Config type:
// config_defaults, config_get, config_set, config_save, and config_load (which leaves
// the config as it was when there is no valid record).
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "link/host_link.hpp"
#include "protocol/frame.hpp"
#include "protocol/messages.gen.hpp"
#include "protocol/param_check.hpp"
#include "storage/storage.hpp"

namespace tilde {
namespace services {

using Uid = uint8_t[16];

template <typename App, typename Config, typename HostQueue, typename TwinQueue>
class BoardServices {
 public:
  const Config& config() const { return config_; }

  // Bytes from the host and from the twin link; each decoded frame goes to frame().
  void on_host_bytes(const uint8_t* data, size_t n, uint32_t now_us) {
    feed_frames(host_rx_, data, n, [&](const proto::FrameView& f) { app().frame(f, proto::Port::HOST, now_us); });
  }
  void on_twin_bytes(const uint8_t* data, size_t n, uint32_t now_us) {
    feed_frames(twin_rx_, data, n, [&](const proto::FrameView& f) { app().frame(f, proto::Port::TWIN, now_us); });
  }

  // Bytes the board lost before the decoder (UART overrun, full buffer), per port.
  void set_rx_lost(proto::Port port, uint32_t n) { rx_lost_[port == proto::Port::HOST ? 0 : 1] = n; }

 protected:
  // LOAD clears CALIBRATION_DEFAULTS unless the app says otherwise.
  static constexpr bool kLoadClearsDefaults = true;

  BoardServices(Storage& storage, HostQueue& host_tx, TwinQueue& twin_tx)
      : storage_(storage), config_(), host_(host_tx), twin_tx_(twin_tx) {
    config_defaults(config_);
  }

  // Boot: both decoders afresh, both queues empty, the sequence restarted.
  void boot_links() {
    host_rx_ = proto::StreamDecoder();
    twin_rx_ = proto::StreamDecoder();
    host_.reset();
    twin_tx_.consume(twin_tx_.size());
  }

  // Boot: the stored configuration, or the defaults, flagged.
  void boot_config() {
    config_defaults(config_);
    calibration_defaults_ = !config_load(storage_, config_);
    dirty_ = false;
  }

  // The status bits these services own.
  uint16_t config_status() const {
    uint16_t s = 0;
    if (calibration_defaults_) {
      s = static_cast<uint16_t>(s | proto::status::kCalibrationDefaults);
    }
    if (dirty_) {
      s = static_cast<uint16_t>(s | proto::status::kConfigDirty);
    }
    return s;
  }

  // ---- defaults of the app's optional part ----
  void frame(const proto::FrameView& f, proto::Port port, uint32_t now_us) {
    // The twin link carries no requests; its frames are only counted.
    if (port == proto::Port::HOST) {
      serve(f, now_us);
    }
  }
  bool request(const proto::FrameView& f, uint32_t now_us) {
    (void)f;
    (void)now_us;
    return false;
  }
  proto::Error config_gate(uint16_t param) const {
    (void)param;
    return proto::Error::NONE;
  }
  proto::Error config_effect(uint16_t param, uint32_t now_us) {
    (void)param;
    (void)now_us;
    return proto::Error::NONE;
  }
  proto::Error store_gate(uint8_t action, uint16_t& detail) const {
    (void)action;
    (void)detail;
    return proto::Error::NONE;
  }
  void faults_cleared(uint16_t mask) { (void)mask; }

  // One request from the host.
  void serve(const proto::FrameView& f, uint32_t now_us) {
    switch (f.id) {
      case proto::Hello::kId:
        serve_hello(f);
        break;
      case proto::Ping::kId:
        serve_ping(f, now_us);
        break;
      case proto::ConfigGet::kId:
        serve_config_get(f);
        break;
      case proto::ConfigSet::kId:
        serve_config_set(f, now_us);
        break;
      case proto::ConfigStore::kId:
        serve_config_store(f);
        break;
      case proto::StatsGet::kId:
        serve_stats(f, now_us);
        break;
      case proto::FaultClear::kId:
        serve_fault_clear(f);
        break;
      default:
        if (!app().request(f, now_us)) {
          host_.nack(f, proto::Error::UNKNOWN_MESSAGE, f.id);
        }
        break;
    }
  }

  Storage& storage_;
  Config config_;
  bool calibration_defaults_ = false;  // booted on the defaults (no valid record)
  bool dirty_ = false;                 // changed since the last SAVE or LOAD
  proto::StreamDecoder host_rx_;
  proto::StreamDecoder twin_rx_;
  uint32_t rx_lost_[2] = {0, 0};
  HostLink<HostQueue> host_;
  TwinQueue& twin_tx_;

 private:
  App& app() { return static_cast<App&>(*this); }
  const App& app() const { return static_cast<const App&>(*this); }

  // One function per request. HELLO stays out of line: inlined, INFO's frame buffer sat
  // in serve()'s stack frame under every other request (+92 B of stack on the AVR).
  __attribute__((noinline)) void serve_hello(const proto::FrameView& f) {
    host_.info(f, app().kind(), app().uid(), app().capabilities(), app().status());
  }

  void serve_ping(const proto::FrameView& f, uint32_t now_us) { host_.pong(f, now_us); }

  void serve_config_get(const proto::FrameView& f) {
    host_.config_get(f, [this](uint16_t param, uint8_t index, int32_t& value) {
      return config_get(config_, param, index, value);
    });
  }

  void serve_config_set(const proto::FrameView& f, uint32_t now_us) {
    proto::ConfigSet s{};
    if (!host_.take(f, s)) {
      return;
    }
    const proto::Error gate =
        proto::param_mode_ok(s.param, app().mode()) ? app().config_gate(s.param) : proto::Error::BAD_MODE;
    if (gate != proto::Error::NONE) {
      host_.nack(f, gate, s.param);
      return;
    }
    uint16_t detail = 0;
    const proto::Error e = config_set(config_, s.param, s.index, s.value, detail);
    if (e != proto::Error::NONE) {
      host_.nack(f, e, detail);
      return;
    }
    dirty_ = true;
    app().apply_config();
    const proto::Error effect = app().config_effect(s.param, now_us);
    if (effect != proto::Error::NONE) {
      host_.nack(f, effect, s.param);
      return;
    }
    int32_t value = 0;
    config_get(config_, s.param, s.index, value);
    host_.config_value(f, s.param, s.index, value);
  }

  void serve_config_store(const proto::FrameView& f) {
    proto::ConfigStore s{};
    if (!host_.take(f, s)) {
      return;
    }
    uint16_t detail = 0;
    const proto::Error gate = app().store_gate(s.action, detail);
    if (gate != proto::Error::NONE) {
      host_.nack(f, gate, detail);
      return;
    }
    switch (s.action) {
      case static_cast<uint8_t>(proto::ConfigAction::SAVE):
        if (!config_save(storage_, config_)) {
          host_.nack(f, proto::Error::STORAGE, 0);
          return;
        }
        calibration_defaults_ = false;
        dirty_ = false;
        break;
      case static_cast<uint8_t>(proto::ConfigAction::LOAD):
        if (!config_load(storage_, config_)) {  // leaves the config as it was
          host_.nack(f, proto::Error::STORAGE, 0);
          return;
        }
        if (App::kLoadClearsDefaults) {
          calibration_defaults_ = false;
        }
        dirty_ = false;
        app().apply_config();
        break;
      case static_cast<uint8_t>(proto::ConfigAction::DEFAULTS):
        config_defaults(config_);
        dirty_ = true;
        app().apply_config();
        break;
      default:
        host_.nack(f, proto::Error::BAD_VALUE, s.action);
        return;
    }
    host_.ack(f);
  }

  void serve_stats(const proto::FrameView& f, uint32_t now_us) {
    proto::StatsGet g{};
    if (!host_.take(f, g)) {
      return;
    }
    if (!proto::is_valid_port(g.port)) {
      host_.nack(f, proto::Error::BAD_VALUE, g.port);
      return;
    }
    const bool host = g.port == static_cast<uint8_t>(proto::Port::HOST);
    proto::Stats s;
    s.request_seq = f.seq;
    // Counted before this STATS frame is queued.
    fill_link_stats(s, static_cast<proto::Port>(g.port), now_us, host ? host_rx_.counters() : twin_rx_.counters(),
                    rx_lost_[host ? 0 : 1], host ? host_.queue().frames() : twin_tx_.frames(),
                    host ? host_.queue().dropped() : twin_tx_.dropped());
    app().loop_stats(s);
    s.status = app().status();
    host_.send(s);
  }

  void serve_fault_clear(const proto::FrameView& f) {
    proto::FaultClear c{};
    if (!host_.take(f, c)) {
      return;
    }
    if ((c.mask & (1U << static_cast<unsigned>(proto::FaultCode::CALIBRATION_DEFAULTS))) != 0U) {
      calibration_defaults_ = false;
    }
    app().faults_cleared(c.mask);
    host_.ack(f);
  }
};

}  // namespace services
}  // namespace tilde

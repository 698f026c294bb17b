// The board end of the host link, shared by both boards: frames go out through one
// sequence counter into the port's transmit queue, with ACK/NACK and the replies every
// board builds the same way; each reply names its request's seq (request_seq), so a
// host can have several requests of one kind in flight. Received bytes go through
// feed_frames().
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/frame.hpp"
#include "protocol/messages.gen.hpp"
#include "version.hpp"

namespace tilde {

// Decodes `data` and calls on_frame(const proto::FrameView&) for every complete frame.
template <typename OnFrame>
void feed_frames(proto::StreamDecoder& d, const uint8_t* data, size_t n, OnFrame&& on_frame) {
  size_t off = 0;
  while (off < n) {
    proto::FrameView f;
    bool got = false;
    off += d.feed(data + off, n - off, f, got);
    if (got) {
      on_frame(f);
    }
  }
}

// A STATS frame's link fields for one port; the board adds its loop figures and status.
inline void fill_link_stats(proto::Stats& s, proto::Port port, uint32_t now_us, const proto::DecodeCounters& c,
                            uint32_t rx_lost, uint32_t tx_frames, uint32_t tx_dropped) {
  s.port = static_cast<uint8_t>(port);
  s.uptime_us = now_us;
  s.rx_bytes = c.bytes;
  s.rx_frames = c.frames;
  s.rx_lost = rx_lost;
  s.tx_frames = tx_frames;
  s.tx_dropped = tx_dropped;
  s.err_short = c.err_short;
  s.err_too_long = c.err_too_long;
  s.err_cobs = c.err_cobs;
  s.err_crc = c.err_crc;
  s.err_version = c.err_version;
  s.err_unknown_id = c.err_unknown_id;
  s.err_length = c.err_length;
}

template <typename Queue>
class HostLink {
 public:
  explicit HostLink(Queue& tx) : tx_(tx) {}

  // Empties the queue and restarts the sequence (a boot).
  void reset() {
    tx_.consume(tx_.size());
    seq_ = 0;
  }

  template <typename M>
  void send(const M& m) {
    uint8_t wire[proto::kMaxWireFrame];
    const size_t n = proto::encode_message(m, seq_++, wire, sizeof wire);
    tx_.push(wire, n);
  }

  void ack(const proto::FrameView& f) {
    proto::Ack a;
    a.request_id = f.id;
    a.request_seq = f.seq;
    send(a);
  }

  void nack(const proto::FrameView& f, proto::Error e, uint16_t detail) {
    proto::Nack m;
    m.request_id = f.id;
    m.request_seq = f.seq;
    m.error = static_cast<uint8_t>(e);
    m.detail = detail;
    send(m);
  }

  // Unpacks a request; a payload of the wrong size is answered NACK BAD_LENGTH.
  template <typename M>
  bool take(const proto::FrameView& f, M& m) {
    if (proto::unpack(f.payload, f.len, m)) {
      return true;
    }
    nack(f, proto::Error::BAD_LENGTH, f.id);
    return false;
  }

  void info(const proto::FrameView& f, proto::BoardKind kind, const uint8_t (&uid)[16], uint32_t capabilities,
            uint16_t status) {
    proto::Info m;
    m.request_seq = f.seq;
    m.board_kind = static_cast<uint8_t>(kind);
    m.fw_major = kFwMajor;
    m.fw_minor = kFwMinor;
    m.fw_patch = kFwPatch;
    m.protocol_version = proto::kProtocolVersion;
    m.schema_hash = proto::kSchemaHash;
    for (size_t i = 0; i < sizeof uid; ++i) {
      m.board_uid[i] = uid[i];
    }
    m.capabilities = capabilities;
    m.status = status;
    m.n_joints = static_cast<uint8_t>(proto::kJoints);
    send(m);
  }

  void pong(const proto::FrameView& f, uint32_t now_us) {
    proto::Ping p{};
    if (!take(f, p)) {
      return;
    }
    proto::Pong r;
    r.request_seq = f.seq;
    r.token = p.token;
    r.host_time_us = p.host_time_us;
    r.mcu_rx_us = now_us;
    r.mcu_tx_us = now_us;
    send(r);
  }

  // CONFIG_GET answered from the board's getter,
  // proto::Error get(uint16_t param, uint8_t index, int32_t& value): the value or a NACK.
  template <typename Get>
  void config_get(const proto::FrameView& f, Get&& get) {
    proto::ConfigGet g{};
    if (!take(f, g)) {
      return;
    }
    int32_t value = 0;
    const proto::Error e = get(g.param, g.index, value);
    if (e != proto::Error::NONE) {
      nack(f, e, e == proto::Error::BAD_INDEX ? g.index : g.param);  // as CONFIG_SET names them
    } else {
      config_value(f, g.param, g.index, value);
    }
  }

  void config_value(const proto::FrameView& f, uint16_t param, uint8_t index, int32_t value) {
    proto::ConfigValue v;
    v.request_seq = f.seq;
    v.param = param;
    v.index = index;
    v.value = value;
    send(v);
  }

  Queue& queue() { return tx_; }

 private:
  Queue& tx_;
  uint16_t seq_ = 0;
};

}  // namespace tilde

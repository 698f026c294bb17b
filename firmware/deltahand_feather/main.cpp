// DeltaHand (Adafruit Feather M0) firmware entry point. A placeholder until the
// DeltaHand issue lands: it proves the board layer builds against the portable
// protocol core, and answers HELLO with INFO so the SDK can identify the board.
#include <Arduino.h>

#include "protocol/frame.hpp"

namespace {

using namespace tilde::proto;

StreamDecoder g_rx;
uint16_t g_tx_seq = 0;

void send_info() {
  Info info{};
  info.board_kind = static_cast<uint8_t>(BoardKind::DELTAHAND);
  info.protocol_version = kProtocolVersion;
  info.schema_hash = kSchemaHash;
  info.capabilities = 0;
  info.n_joints = static_cast<uint8_t>(kJoints);
  uint8_t wire[kMaxWireFrame];
  const size_t n = encode_message(info, g_tx_seq++, wire, sizeof wire);
  Serial.write(wire, n);
}

}  // namespace

void setup() { Serial.begin(115200); }

void loop() {
  uint8_t buf[64];
  size_t n = 0;
  while (n < sizeof buf && Serial.available() > 0) {
    buf[n++] = static_cast<uint8_t>(Serial.read());
  }
  size_t off = 0;
  while (off < n) {
    FrameView f;
    bool got = false;
    off += g_rx.feed(buf + off, n - off, f, got);
    if (got && f.id == Hello::kId) {
      send_info();
    }
  }
}

// DeltaHand (Adafruit Feather M0, Adafruit SAMD core): board wiring only. Everything
// the board does lives in common/deltahand, common/control and common/drivers and is
// tested natively, on the emulated Cortex-M0 and in the virtual DeltaHand.
//   Serial   native USB CDC: the host link (the baud rate is ignored)
//   Serial1  the hardware UART on pins 0/1: twin link from the TeleHand at kTwinBaud
//   Wire     I2C at I2C_KHZ (400 kHz): three ADS1015s and three motor FeatherWings
// The loop moves bytes between the ports and the app, and calls poll(), which makes at
// most one I2C transaction (about 0.1 ms), so neither port waits long. Hardware
// addresses are read in samd_hw.cpp and samd_flash.cpp only, so that this file runs
// natively against fakes of the core (firmware/test/feather).
#include <Arduino.h>
#include <string.h>

#include "board_map.hpp"
#include "deltahand/deltahand_app.hpp"
#include "drivers/adc_bank.hpp"
#include "drivers/motor_bank.hpp"
#include "flash_storage.hpp"
#include "samd_hw.hpp"
#include "wire_bus.hpp"

namespace {

using namespace tilde;

feather::WireBus g_bus;
feather::FlashStorage g_storage;
drivers::AdcBank g_adc(g_bus, board::kAdcAddr, board::kAdcMap);
drivers::MotorBank g_motors(g_bus, board::kMotorAddr, board::kMotorMap);
deltahand::HostQueue g_host_tx;
deltahand::TwinQueue g_twin_tx;
// Whether the last byte each port took was inside a frame.
bool g_host_mid_frame = false;
bool g_twin_mid_frame = false;

deltahand::BoardInfo board_info() {
  deltahand::BoardInfo info{};
  info.kind = proto::BoardKind::DELTAHAND;
  info.persistent = true;
  info.is_virtual = false;
  // The SAMD21's 128-bit serial number, each word least significant byte first.
  uint32_t words[4];
  feather::read_serial_words(words);
  for (size_t i = 0; i < 16; ++i) {
    info.uid[i] = static_cast<uint8_t>(words[i / 4U] >> (8U * (i % 4U)));
  }
  return info;
}

deltahand::App g_app(g_storage, g_adc, g_motors, g_host_tx, g_twin_tx, board_info());

// Drops the rest of the frame at the head of the queue up to its delimiter (COBS
// keeps 0x00 out of frames), which stays queued.
template <typename Queue>
void skip_to_delimiter(Queue& q) {
  const uint8_t* p = nullptr;
  for (size_t n = q.peek(p); n > 0U; n = q.peek(p)) {
    const uint8_t* z = static_cast<const uint8_t*>(memchr(p, 0, n));
    q.consume(z != nullptr ? static_cast<size_t>(z - p) : n);
    if (z != nullptr) {
      return;
    }
  }
}

// Hands the port what it takes now. Only 1..n from write() are bytes sent: the SAMD
// core's USB Serial returns 0 while no host has the port open (nothing taken: try
// again later), and (size_t)-1 when the device is not configured (a bus reset:
// replugged, re-enumerating) or a send timed out, its last packet lost (CDC.cpp,
// USBCore.cpp). After -1 in mid-frame the rest of that frame goes but its delimiter:
// the new host session starts on a frame boundary, and a reader that saw the frame's
// start rejects just that frame.
template <typename Port, typename Queue>
void drain(Port& port, Queue& q, bool& mid_frame) {
  const uint8_t* p = nullptr;
  size_t n = q.peek(p);
  if (n == 0U) {
    return;
  }
  const int room = port.availableForWrite();
  if (room <= 0) {
    return;
  }
  if (n > static_cast<size_t>(room)) {
    n = static_cast<size_t>(room);
  }
  const size_t sent = port.write(p, n);
  if (sent >= 1U && sent <= n) {
    mid_frame = p[sent - 1U] != 0U;
    q.consume(sent);
  } else if (sent > n && mid_frame) {
    skip_to_delimiter(q);
  }
}

template <typename Port>
size_t read_port(Port& port, uint8_t* buf, size_t cap) {
  size_t n = 0;
  while (n < cap && port.available() > 0) {
    buf[n++] = static_cast<uint8_t>(port.read());
  }
  return n;
}

// micros() is unsigned long on the core (32 bits on the M0); the app counts in uint32_t.
uint32_t now_us() { return static_cast<uint32_t>(micros()); }

}  // namespace

void setup() {
  pinMode(board::kPinLed, OUTPUT);
  Serial.begin(115200);
  Serial1.begin(proto::kTwinBaud);  // from protocol/tilde.yaml
  g_bus.begin(400000UL);
  g_motors.begin(board::kPwmHz);  // all motors coast before anything else happens
  g_app.begin(now_us());
}

void loop() {
  if (g_app.take_bus_change()) {
    Wire.setClock(static_cast<uint32_t>(g_app.config().i2c_khz) * 1000UL);
  }
  uint8_t buf[128];
  const uint32_t now = now_us();
  size_t n = read_port(Serial, buf, sizeof buf);
  if (n > 0U) {
    g_app.on_host_bytes(buf, n, now);
  }
  n = read_port(Serial1, buf, sizeof buf);
  if (n > 0U) {
    g_app.on_twin_bytes(buf, n, now);
  }
  g_app.poll(now_us());
  if (!feather::usb_tx_pending()) {
    drain(Serial, g_host_tx, g_host_mid_frame);
  }
  drain(Serial1, g_twin_tx, g_twin_mid_frame);
  digitalWrite(board::kPinLed, g_app.controller().fault_flags() != 0U ? HIGH : LOW);
}

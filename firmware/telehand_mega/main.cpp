// TeleHand (Arduino Mega 2560): board wiring only. Sampling runs in the Timer1 and
// ADC interrupts (adc_sampler.cpp); everything else lives in common/telehand and is
// tested natively. Serial (UART0, USB) is the host link at 1 Mbaud; Serial1 (pins
// 18/19) is the twin link to the DeltaHand's Serial1, also at 1 Mbaud.
#include <Arduino.h>

#include "adc_sampler.hpp"
#include "eeprom_storage.hpp"
#include "telehand/telehand_app.hpp"

namespace {

using tilde::telehand::App;
using tilde::telehand::Scan;

constexpr unsigned long kHostBaud = 1000000UL;
constexpr unsigned long kTwinBaud = 1000000UL;

tilde::telehand_mega::EepromStorage g_storage;
App g_app(g_storage);

uint32_t g_last_us = 0;
uint32_t g_window_start_us = 0;
uint32_t g_idle_us = 0;
uint32_t g_scans_at_window = 0;

template <typename Queue>
bool pump(Queue& q, HardwareSerial& port) {
  // Never block: write only what the UART's ring can take now.
  bool wrote = false;
  int room = port.availableForWrite();
  while (room > 0 && !q.empty()) {
    const uint8_t* p = nullptr;
    size_t n = q.peek(p);
    if (n > static_cast<size_t>(room)) {
      n = static_cast<size_t>(room);
    }
    port.write(p, n);
    q.consume(n);
    wrote = true;
    room -= static_cast<int>(n);
  }
  return wrote;
}

bool read_port(HardwareSerial& port, bool host, uint32_t now) {
  uint8_t buf[64];
  size_t n = 0;
  while (n < sizeof buf && port.available() > 0) {
    buf[n++] = static_cast<uint8_t>(port.read());
  }
  if (n == 0U) {
    return false;
  }
  if (host) {
    g_app.on_host_bytes(buf, n, now);
  } else {
    g_app.on_twin_bytes(buf, n, now);
  }
  return true;
}

void update_timing(uint32_t now) {
  const uint32_t elapsed = now - g_window_start_us;
  if (elapsed < 1000000UL) {
    return;
  }
  const tilde::telehand_mega::SamplerStats s = tilde::telehand_mega::sampler_stats_take();
  tilde::telehand::Timing t;
  t.loop_hz = static_cast<uint16_t>(((s.scans - g_scans_at_window) * 1000000ULL) / elapsed);
  t.jitter_us = s.jitter_us;
  t.overruns = s.overruns;
  t.idle_permille = static_cast<uint16_t>((static_cast<uint64_t>(g_idle_us) * 1000U) / elapsed);
  g_app.set_timing(t);
  g_scans_at_window = s.scans;
  g_window_start_us = now;
  g_idle_us = 0;
}

}  // namespace

void setup() {
  Serial.begin(kHostBaud);
  Serial1.begin(kTwinBaud);
  // A floating read and the boot time seed the board id the first time only.
  const uint32_t entropy = (static_cast<uint32_t>(analogRead(A15)) << 16U) ^ micros();
  g_app.begin(entropy);
  g_last_us = micros();
  g_window_start_us = g_last_us;
}

void loop() {
  bool work = false;
  if (g_app.take_sampler_change()) {
    const tilde::telehand::Config& c = g_app.config();
    tilde::telehand_mega::sampler_begin(c.pin, static_cast<uint8_t>(tilde::telehand::kSliders), c.scan_hz,
                                        c.oversample);
  }
  Scan scan;
  if (tilde::telehand_mega::sampler_take(scan)) {
    g_app.on_scan(scan);
    work = true;
  }
  const uint32_t now = micros();
  work = read_port(Serial, true, now) || work;
  work = read_port(Serial1, false, now) || work;
  // Waiting for UART room is idle time; filling the UART ring is work.
  work = pump(g_app.host_tx(), Serial) || work;
  work = pump(g_app.twin_tx(), Serial1) || work;
  // An iteration that found nothing to do counts as idle, start to end.
  const uint32_t end = micros();
  if (!work) {
    g_idle_us += end - g_last_us;
  }
  g_last_us = end;
  update_timing(end);
}

// TeleHand (Arduino Mega 2560): board wiring only. Sampling runs in the Timer1 and
// ADC interrupts (adc_sampler.cpp); everything else lives in common/telehand and is
// tested natively. USART0 (USB) is the host link, 1 Mbaud by default; USART1 (pins
// 18/19) is the twin link to the DeltaHand's Serial1 at kTwinBaud (2 Mbaud). Both run on
// uart.cpp rather than HardwareSerial (see there why); the Arduino core still
// provides init(), micros() and main().
#include <Arduino.h>

#include "adc_sampler.hpp"
#include "eeprom_storage.hpp"
#include "uart.hpp"
#include "telehand/telehand_app.hpp"

namespace {

using tilde::telehand::App;
using tilde::telehand::Scan;


tilde::telehand_mega::EepromStorage g_storage;
App g_app(g_storage, tilde::telehand_mega::g_uart0_tx, tilde::telehand_mega::g_uart1_tx);

uint32_t g_last_us = 0;
uint32_t g_window_start_us = 0;
uint32_t g_idle_us = 0;
uint32_t g_scans_at_window = 0;

constexpr uint8_t kHost = 0;
constexpr uint8_t kTwin = 1;

bool read_port(uint8_t uart, uint32_t now) {
  uint8_t buf[128];
  const size_t n = tilde::telehand_mega::uart_read(uart, buf, sizeof buf);
  if (n == 0U) {
    return false;
  }
  if (uart == kHost) {
    g_app.on_host_bytes(buf, n, now);
  } else {
    g_app.on_twin_bytes(buf, n, now);
  }
  return true;
}

uint32_t lost(uint8_t uart) {
  const tilde::telehand_mega::UartCounters c = tilde::telehand_mega::uart_counters(uart);
  return c.rx_overflow + c.rx_overrun + c.rx_framing;
}

void update_timing(uint32_t now) {
  const uint32_t elapsed = now - g_window_start_us;
  if (elapsed < 1000000UL) {
    return;
  }
  const tilde::telehand_mega::SamplerStats s = tilde::telehand_mega::sampler_stats_take();
  tilde::telehand::Timing t;
  t.loop_hz = static_cast<uint16_t>(((s.scans - g_scans_at_window) * 1000000ULL + elapsed / 2U) / elapsed);
  t.jitter_us = s.jitter_us;
  t.overruns = s.overruns + s.skipped;
  t.idle_permille = static_cast<uint16_t>((static_cast<uint64_t>(g_idle_us) * 1000U) / elapsed);
  g_app.set_timing(t);
  g_app.set_rx_lost(tilde::proto::Port::HOST, lost(kHost));
  g_app.set_rx_lost(tilde::proto::Port::TWIN, lost(kTwin));
  g_scans_at_window = s.scans;
  g_window_start_us = now;
  g_idle_us = 0;
}

}  // namespace

void setup() {
  // A floating read and the boot time seed the board id the first time only.
  const uint32_t entropy = (static_cast<uint32_t>(analogRead(A15)) << 16U) ^ micros();
  g_app.begin(entropy);
  // HOST_BAUD is stored; 1 Mbaud by default. The UART interrupts drain the app's queues.
  tilde::telehand_mega::uart_begin(kHost, g_app.config().host_baud);
  tilde::telehand_mega::uart_begin(kTwin, tilde::proto::kTwinBaud);  // from protocol/tilde.yaml
  g_last_us = micros();
  g_window_start_us = g_last_us;
}

void loop() {
  bool work = false;
  if (g_app.take_sampler_change()) {
    const tilde::telehand::Config& c = g_app.config();
    tilde::telehand_mega::sampler_begin(c.pin, static_cast<uint8_t>(tilde::telehand::kSliders), c.scan_hz,
                                        c.oversample, tilde::telehand::adc_prescaler_bits(c.adc_clock_khz));
  }
  Scan scan;
  if (tilde::telehand_mega::sampler_take(scan)) {
    g_app.on_scan(scan);  // the twin frame goes out now
    tilde::telehand_mega::uart_kick(kTwin);
    work = true;
  } else {
    work = g_app.poll();  // then the host stream, in the time left
  }
  const uint32_t now = micros();
  work = read_port(kHost, now) || work;
  work = read_port(kTwin, now) || work;
  tilde::telehand_mega::uart_kick(kHost);
  tilde::telehand_mega::uart_kick(kTwin);
  // An iteration that found nothing to do counts as idle, start to end.
  const uint32_t end = micros();
  if (!work) {
    g_idle_us += end - g_last_us;
  }
  g_last_us = end;
  update_timing(end);
}

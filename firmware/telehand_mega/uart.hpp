// Interrupt-driven USART0/USART1. Used instead of the core's HardwareSerial: at
// 1 Mbaud on both ports, HardwareSerial's byte-wise virtual write() into its own
// ring plus its transmit ISR cost about 120 cycles per byte, a third of the CPU at
// 1 kHz streaming. Here the transmit interrupt takes bytes straight from the
// application's frame queue (no copy), and receive counts what HardwareSerial
// hides: overruns, framing errors and a full ring.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "link/tx_queue.hpp"

namespace tilde {
namespace telehand_mega {

struct UartCounters {
  uint32_t rx_overflow;  // bytes lost because the receive ring was full
  uint32_t rx_overrun;   // bytes lost in the USART itself (DOR)
  uint32_t rx_framing;   // bytes with a framing error (FE), dropped
};

using UartTxQueue = TxQueue<256>;

// `index` 0 = USART0 (USB, host link), 1 = USART1 (pins 18/19, twin link).
void uart_begin(uint8_t index, uint32_t baud);
// The queue each transmit interrupt drains: push frames here, then uart_kick().
extern UartTxQueue g_uart0_tx;
extern UartTxQueue g_uart1_tx;
UartTxQueue& uart_tx_queue(uint8_t index);
// Copies up to n received bytes; returns how many.
size_t uart_read(uint8_t index, uint8_t* out, size_t n);
// Starts the transmit interrupt when its queue holds bytes; call after pushing.
void uart_kick(uint8_t index);
UartCounters uart_counters(uint8_t index);

}  // namespace telehand_mega
}  // namespace tilde

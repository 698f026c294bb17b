#include "uart.hpp"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

namespace tilde {
namespace telehand_mega {
namespace {

// 256-byte receive ring with 8-bit indices: index updates are single, atomic stores.
struct Port {
  uint8_t rx[256];
  volatile uint8_t rx_head;  // written by the RX ISR
  volatile uint8_t rx_tail;  // written by the main loop

  volatile uint32_t rx_overflow;
  volatile uint32_t rx_overrun;
  volatile uint32_t rx_framing;
};

Port g_port[2];

}  // namespace

// The transmit queues, at fixed addresses the assembly interrupts below use.
UartTxQueue g_uart0_tx;
UartTxQueue g_uart1_tx;

namespace {

struct Regs {
  volatile uint8_t* ucsra;
  volatile uint8_t* ucsrb;
  volatile uint8_t* ucsrc;
  volatile uint16_t* ubrr;
  volatile uint8_t* udr;
};

Regs regs(uint8_t index) {
  if (index == 0U) {
    return Regs{&UCSR0A, &UCSR0B, &UCSR0C, &UBRR0, &UDR0};
  }
  return Regs{&UCSR1A, &UCSR1B, &UCSR1C, &UBRR1, &UDR1};
}

// Same bit positions on USART0 and USART1.
constexpr uint8_t kRxen = 1U << RXEN0;
constexpr uint8_t kTxen = 1U << TXEN0;
constexpr uint8_t kRxcie = 1U << RXCIE0;
constexpr uint8_t kUdrie = 1U << UDRIE0;

inline void rx_isr(Port& p, volatile uint8_t& ucsra, volatile uint8_t& udr) {
  const uint8_t status = ucsra;
  const uint8_t b = udr;
  if ((status & (1U << DOR0)) != 0U) {
    p.rx_overrun = p.rx_overrun + 1U;
  }
  if ((status & (1U << FE0)) != 0U) {
    p.rx_framing = p.rx_framing + 1U;
    return;
  }
  const uint8_t head = p.rx_head;
  const uint8_t next = static_cast<uint8_t>(head + 1U);
  if (next == p.rx_tail) {
    p.rx_overflow = p.rx_overflow + 1U;
    return;
  }
  p.rx[head] = b;
  p.rx_head = next;
}

}  // namespace

UartTxQueue& uart_tx_queue(uint8_t index) { return index == 0U ? g_uart0_tx : g_uart1_tx; }

void uart_begin(uint8_t index, uint32_t baud) {
  const Regs r = regs(index);
  Port& p = g_port[index];
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    *r.ucsrb = 0;
    p.rx_head = p.rx_tail = 0;
    // Double speed (U2X): the exact divisor for 1 Mbaud at 16 MHz (UBRR = 1).
    const uint32_t div = (F_CPU / 4UL / baud - 1UL) / 2UL;
    *r.ubrr = static_cast<uint16_t>(div > 4095UL ? 4095UL : div);
    *r.ucsra = static_cast<uint8_t>(1U << U2X0);
    *r.ucsrc = static_cast<uint8_t>((1U << UCSZ01) | (1U << UCSZ00));  // 8N1
    *r.ucsrb = static_cast<uint8_t>(kRxen | kTxen | kRxcie);
  }
}

size_t uart_read(uint8_t index, uint8_t* out, size_t n) {
  Port& p = g_port[index];
  uint8_t tail = p.rx_tail;
  const uint8_t head = p.rx_head;
  size_t k = 0;
  while (tail != head && k < n) {
    out[k++] = p.rx[tail];
    tail = static_cast<uint8_t>(tail + 1U);
  }
  p.rx_tail = tail;
  return k;
}

void uart_kick(uint8_t index) {
  if (uart_tx_queue(index).empty()) {
    return;
  }
  const Regs r = regs(index);
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { *r.ucsrb = static_cast<uint8_t>(*r.ucsrb | kUdrie); }
}

UartCounters uart_counters(uint8_t index) {
  UartCounters c;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    c.rx_overflow = g_port[index].rx_overflow;
    c.rx_overrun = g_port[index].rx_overrun;
    c.rx_framing = g_port[index].rx_framing;
  }
  return c;
}

}  // namespace telehand_mega
}  // namespace tilde

using tilde::telehand_mega::g_port;
using tilde::telehand_mega::g_uart0_tx;
using tilde::telehand_mega::g_uart1_tx;

ISR(USART0_RX_vect) { tilde::telehand_mega::rx_isr(g_port[0], UCSR0A, UDR0); }
ISR(USART1_RX_vect) { tilde::telehand_mega::rx_isr(g_port[1], UCSR1A, UDR1); }

// Transmit: one byte from the queue into UDRn, or switch UDRIEn off when it is empty.
// Hand-written because the compiler's version saves twelve registers for this; this
// one costs about 45 cycles a byte, and at 1 Mbaud a byte leaves every 160 cycles.
#define TILDE_UDRE_ISR(VECT, QUEUE, UDR_REG, UCSRB_REG, UDRIE_BIT)                                  \
  ISR(VECT, ISR_NAKED) {                                                                \
    __asm__ __volatile__(                                                               \
        "push r24\n\t"                                                                   \
        "in r24, __SREG__\n\t"                                                           \
        "push r24\n\t"                                                                   \
        "push r30\n\t"                                                                   \
        "push r31\n\t"                                                                   \
        "lds r24, %[tail]\n\t"                                                           \
        "lds r30, %[head]\n\t"                                                           \
        "cp r24, r30\n\t"                                                                \
        "breq 1f\n\t"                                                                    \
        "mov r30, r24\n\t"                                                               \
        "ldi r31, 0\n\t"                                                                 \
        "subi r30, lo8(-(%[buf]))\n\t"                                                   \
        "sbci r31, hi8(-(%[buf]))\n\t"                                                   \
        "inc r24\n\t"                                                                    \
        "sts %[tail], r24\n\t"                                                           \
        "ld r24, Z\n\t"                                                                  \
        "sts %[udr], r24\n\t"                                                            \
        "rjmp 2f\n\t"                                                                    \
        "1:\n\t"                                                                         \
        "lds r24, %[ucsrb]\n\t"                                                          \
        "andi r24, %[keep]\n\t"                                                          \
        "sts %[ucsrb], r24\n\t"                                                          \
        "2:\n\t"                                                                         \
        "pop r31\n\t"                                                                    \
        "pop r30\n\t"                                                                    \
        "pop r24\n\t"                                                                    \
        "out __SREG__, r24\n\t"                                                          \
        "pop r24\n\t"                                                                    \
        "reti\n\t" ::[tail] "i"(&(QUEUE).tail_),                                         \
        [head] "i"(&(QUEUE).head_), [buf] "i"((QUEUE).buf_), [udr] "i"(_SFR_MEM_ADDR(UDR_REG)), \
        [ucsrb] "i"(_SFR_MEM_ADDR(UCSRB_REG)), [keep] "M"(0xFF ^ (1 << (UDRIE_BIT)))); \
  }

TILDE_UDRE_ISR(USART0_UDRE_vect, g_uart0_tx, UDR0, UCSR0B, UDRIE0)
TILDE_UDRE_ISR(USART1_UDRE_vect, g_uart1_tx, UDR1, UCSR1B, UDRIE1)

/* The virtual TeleHand's UARTs: the frame time from the registers, the receiver on a
 * simulated wire (simavr's lets a polling reader take two bytes per frame), firmware
 * output into the host port, and the ports themselves (firmware/sim/common). */
#include <string.h>

#include <sim_cycle_timers.h>
#include <sim_interrupts.h>
#include <sim_io.h>
#include <sim_irq.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

/* simavr 1.6 takes 1 start + data + 1 parity + stop bits per frame, parity or not: 11
 * bit times for 8N1. Recompute the frame time from the registers whenever the
 * firmware writes one of them. */
static void uart_fix_timing(uart_port_t* u) {
  avr_t* avr = g.avr;
  avr_uart_t* p = u->uart;
  if (g.simavr_uart_timing || p == NULL) {
    return;
  }
  const uint32_t ubrr = (uint32_t)avr->data[p->ubrrl.reg] | ((uint32_t)(avr->data[p->ubrrh.reg] & 0x0Fu) << 8);
  const uint32_t ucsz = (uint32_t)avr_regbit_get(avr, p->ucsz) | ((uint32_t)avr_regbit_get(avr, p->ucsz2) << 2);
  static const uint32_t databits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
  const uint32_t parity = (avr->data[p->r_ucsrc] & 0x30u) != 0 ? 1u : 0u; /* UPMn1:0 */
  const uint32_t stop = 1u + avr_regbit_get(avr, p->usbs);
  const uint32_t bits = 1u + databits[ucsz & 7u] + parity + stop;
  const uint32_t per_bit = (avr_regbit_get(avr, p->u2x) ? 8u : 16u) * (ubrr + 1u);
  p->cycles_per_byte = (avr_cycle_count_t)bits * per_bit;
}

static void uart_rxen_changed(uart_port_t* u);

static void uart_reg_written(uint16_t addr, uint8_t v) {
  (void)v;
  for (int i = 0; i < 2; ++i) {
    avr_uart_t* p = g.uart[i].uart;
    if (p != NULL && (addr == p->r_ucsra || addr == p->r_ucsrb || addr == p->r_ucsrc || addr == p->ubrrl.reg ||
                      addr == p->ubrrh.reg)) {
      uart_fix_timing(&g.uart[i]);
      uart_rxen_changed(&g.uart[i]);
    }
  }
}

/* The receiver. simavr 1.6 hands the firmware bytes from a 64-byte FIFO with RXC
 * raised every frame time, but lets a polling reader take two bytes per frame (twice
 * the wire rate), and makes a byte pushed into an empty FIFO visible a frame late. So
 * the harness owns UDRn reads: host bytes go onto a "wire" that delivers one stop bit
 * per frame time (cycles_per_byte) into the chip's two-byte receive buffer, raising
 * RXC as the hardware does. Where the chip would overrun (buffer full when the next
 * stop bit arrives), the byte is held instead and goes in at the next UDR read:
 * nothing is lost, and nothing arrives faster than the baud rate allows. */
static avr_cycle_count_t uart_rx_wire(struct avr_t* avr, avr_cycle_count_t when, void* param) {
  uart_port_t* u = (uart_port_t*)param;
  avr_uart_t* p = u->uart;
  u->wire_busy = 0;
  if (!u->rxen || u->port.in.len == 0) {
    return 0; /* receiver off (bytes stay queued) or nothing to send */
  }
  if (u->rn == 2) {
    u->held = 1; /* the chip would overrun here; hold the byte instead */
    u->rx_held++;
    return 0;
  }
  const uint8_t b = sim_ring_pop(&u->port.in);
  u->rbuf[u->rn++] = b;
  u->rx_bytes++;
  u->last_stop = g.cycle_base + when;
  sim_trace_byte(&g.trace, u->last_stop, u->index == 0 ? "rx0" : "rx1", b);
  avr_raise_interrupt(avr, &p->rxc); /* sets RXCn; interrupt if RXCIEn */
  if (u->port.in.len == 0) {
    return 0;
  }
  u->wire_busy = 1;
  return when + p->cycles_per_byte; /* the next stop bit */
}

/* Put the next queued byte on the wire; its stop bit comes at `at` (absolute simulated
 * cycles), no earlier than now. */
static void uart_rx_arm(uart_port_t* u, uint64_t at) {
  const uint64_t now = now_cycles();
  u->wire_busy = 1;
  avr_cycle_timer_register(g.avr, at > now ? at - now : 1, uart_rx_wire, u);
}

void uart_feed(uart_port_t* u) {
  if (u->uart == NULL || u->wire_busy || u->held || !u->rxen || u->port.in.len == 0) {
    return;
  }
  const uint64_t now = now_cycles();
  const uint64_t start = u->last_stop > now ? u->last_stop : now; /* start bit */
  uart_rx_arm(u, start + u->uart->cycles_per_byte);
}

static uint8_t uart_udr_read(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  uart_port_t* u = (uart_port_t*)param;
  avr_uart_t* p = u->uart;
  if (u->rn == 0) {
    return avr->data[addr]; /* nothing received: the old value */
  }
  const uint8_t v = u->rbuf[0];
  u->rbuf[0] = u->rbuf[1];
  u->rn--;
  avr->data[addr] = v;
  if (u->rn == 0) {
    avr_clear_interrupt(avr, &p->rxc);
    avr_regbit_clear(avr, p->rxc.raised); /* RXC is sticky in simavr: clear it here */
  } else {
    avr_raise_interrupt(avr, &p->rxc); /* the RX interrupt is level triggered */
  }
  if (u->held) { /* the held byte moves in now */
    u->held = 0;
    uart_rx_arm(u, now_cycles());
  }
  return v;
}

/* UCSRnB written: track RXEN (turning it off flushes the receive buffer). */
static void uart_rxen_changed(uart_port_t* u) {
  const int rxen = avr_regbit_get(g.avr, u->uart->rxen) != 0;
  if (rxen == u->rxen) {
    return;
  }
  u->rxen = rxen;
  if (!rxen) {
    u->rn = 0;
    u->held = 0;
    avr_cycle_timer_cancel(g.avr, uart_rx_wire, u);
    u->wire_busy = 0;
    avr_clear_interrupt(g.avr, &u->uart->rxc);
    avr_regbit_clear(g.avr, u->uart->rxc.raised);
  } else {
    uart_feed(u);
  }
}

void uart_reset_state(uart_port_t* u) {
  u->rn = 0;
  u->wire_busy = 0;
  u->held = 0;
  u->rxen = 0;
}

static void on_uart_tx(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  uart_port_t* u = (uart_port_t*)param;
  const uint8_t b = (uint8_t)(value & 0xFFu);
  u->tx_bytes++;
  sim_trace_byte(&g.trace, now_cycles(), u->index == 0 ? "tx0" : "tx1", b);
  sim_port_send_byte(&u->port, b);
}

void uart_attach(uart_port_t* u) {
  avr_t* avr = g.avr;
  const char name = (char)('0' + u->index);
  u->uart = (avr_uart_t*)find_io("uart", name);
  if (u->uart == NULL) {
    sim_die("simavr's %s has no UART%c", SIM_MCU, name);
  }
  uint32_t flags = 0;
  /* simavr's ioctl numbers are ints made of chars. */
  avr_ioctl(avr, (uint32_t)AVR_IOCTL_UART_GET_FLAGS(name), &flags);
  flags &= ~(uint32_t)(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
  avr_ioctl(avr, (uint32_t)AVR_IOCTL_UART_SET_FLAGS(name), &flags);

  avr_irq_t* out = avr_io_getirq(avr, (uint32_t)AVR_IOCTL_UART_GETIRQ(name), UART_IRQ_OUTPUT);
  avr_irq_register_notify(out, on_uart_tx, u);

  avr_uart_t* p = u->uart;
  avr->io[AVR_DATA_TO_IO(p->r_udr)].r.c = uart_udr_read; /* the receiver is ours */
  avr->io[AVR_DATA_TO_IO(p->r_udr)].r.param = u;
  wrap_write(p->r_ucsra, uart_reg_written);
  wrap_write(p->r_ucsrb, uart_reg_written);
  wrap_write(p->r_ucsrc, uart_reg_written);
  wrap_write(p->ubrrl.reg, uart_reg_written);
  wrap_write(p->ubrrh.reg, uart_reg_written);
}

void uart_open(uart_port_t* u) {
  char err[512];
  if (sim_port_open(&u->port, err, sizeof err) != 0) {
    sim_die("%s", err);
  }
}

void uart_print(const uart_port_t* u) {
  char name[300];
  sim_port_name(&u->port, name, sizeof name);
  fprintf(g.out, "%s %s\n", u->label, name);
}

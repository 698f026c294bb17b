/* The virtual TeleHand's ADC: the data registers are served here from our own
 * 16-channel table (simavr 1.6 keeps only ADC0..7 and samples the input and the mux
 * when ADCL is read, not when the conversion starts), and voltage changes scheduled
 * for a simulated time. */
#include <string.h>

#include <sim_io.h>
#include <sim_irq.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

/* ATmega2560 ADC registers (datasheet 26.8). */
#define REG_ADCL 0x78
#define REG_ADCH 0x79
#define REG_ADCSRA 0x7A
#define REG_ADCSRB 0x7B
#define REG_ADMUX 0x7C
#define ADCSRA_ADSC 0x40
#define ADCSRB_MUX5 0x08
#define ADMUX_ADLAR 0x20

static uint16_t clamp_code(int64_t v, int64_t lo, int64_t hi) {
  return (uint16_t)(v < lo ? lo : v > hi ? hi : v);
}

/* The 10-bit result a conversion started now would produce (two's complement for the
 * differential channels), from ADMUX, ADCSRB and the voltage table. */
static uint16_t adc_convert_now(void) {
  avr_t* avr = g.avr;
  const uint8_t admux = avr->data[REG_ADMUX];
  const uint8_t adcsrb = avr->data[REG_ADCSRB];
  const uint32_t refs_mv[4] = {avr->aref, avr->avcc, 1100, 2560}; /* REFS1:0 */
  const uint32_t vref = refs_mv[admux >> 6];
  if (vref == 0) {
    return 0;
  }
  const unsigned muxi = (admux & 0x1Fu) | ((adcsrb & ADCSRB_MUX5) ? 0x20u : 0u);
  int ch = -1;
  if (muxi < 8u) {
    ch = (int)muxi;
  } else if (muxi >= 0x20u && muxi < 0x28u) {
    ch = 8 + (int)(muxi - 0x20u);
  }
  if (ch >= 0) { /* single ended: ADC = Vin * 1024 / Vref (datasheet 26.7) */
    return clamp_code((int64_t)g.mv[ch] * 1024 / vref, 0, 1023);
  }
  if (muxi == 0x1Eu) { /* 1.1 V bandgap */
    return clamp_code((int64_t)1100 * 1024 / vref, 0, 1023);
  }
  if (muxi == 0x1Fu) { /* 0 V (GND) */
    return 0;
  }
  /* Differential: ADC = (Vpos - Vneg) * gain * 512 / Vref, two's complement. */
  if (g.adc != NULL && muxi < 64u) {
    avr_adc_mux_t m = g.adc->muxmode[muxi];
    if (m.kind == ADC_MUX_DIFF && m.src < ADC_CHANNELS && m.diff < ADC_CHANNELS) {
      const int64_t gain = m.gain != 0 ? (int64_t)m.gain : 1;
      const int64_t d = ((int64_t)g.mv[m.src] - (int64_t)g.mv[m.diff]) * gain * 512 / (int64_t)vref;
      return (uint16_t)(clamp_code(d + 512, 0, 1023) - 512) & 0x3FFu;
    }
  }
  return 0;
}

/* The conversion finished: its sample goes into the data register unless the firmware
 * read ADCL and not yet ADCH (then the result is lost, as on the chip). */
static void adc_complete(void) {
  if (!g.sample_pending) {
    return;
  }
  g.sample_pending = 0;
  if (g.result_locked) {
    g.adc_lost++;
    return;
  }
  g.result_code = g.sample_code;
  g.adc_conversions++;
}

/* ADC_IRQ_OUT_TRIGGER: simavr starts a conversion. Sample and hold now. */
static void on_adc_start(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)value;
  (void)param;
  /* A new conversion can only start once the previous one is over. */
  adc_complete();
  g.sample_code = adc_convert_now();
  g.sample_pending = 1;
}

/* The ADC interrupt flag is raised: the conversion is complete. */
static void on_adc_done(struct avr_irq_t* irq, uint32_t value, void* param) {
  (void)irq;
  (void)param;
  if (value != 0) {
    adc_complete();
  }
}

static void adc_present(void) {
  avr_t* avr = g.avr;
  uint16_t v = g.result_code & 0x3FFu;
  if (avr->data[REG_ADMUX] & ADMUX_ADLAR) {
    v = (uint16_t)(v << 6);
  }
  avr->data[REG_ADCL] = (uint8_t)(v & 0xFFu);
  avr->data[REG_ADCH] = (uint8_t)(v >> 8);
}

/* If the completion notice was missed (simavr does not raise an interrupt that is
 * still pending), a finished conversion shows as ADSC clear. */
static void adc_catch_up(void) {
  if (g.sample_pending && !(g.avr->data[REG_ADCSRA] & ADCSRA_ADSC)) {
    adc_complete();
  }
}

static uint8_t adc_read_l(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  (void)param;
  adc_catch_up();
  adc_present();
  g.result_locked = 1; /* until ADCH is read */
  return avr->data[addr];
}

static uint8_t adc_read_h(struct avr_t* avr, avr_io_addr_t addr, void* param) {
  (void)param;
  if (!g.result_locked) { /* ADCH alone (8-bit, ADLAR) is a valid read */
    adc_catch_up();
  }
  adc_present();
  g.result_locked = 0;
  return avr->data[addr];
}

void adc_attach(void) {
  avr_t* avr = g.avr;
  g.adc = (avr_adc_t*)find_io("adc", 0);
  if (g.adc == NULL) {
    sim_die("simavr's %s has no ADC", SIM_MCU);
  }
  if (g.adc->r_adcl != REG_ADCL || g.adc->r_adch != REG_ADCH || g.adc->r_admux != REG_ADMUX ||
      g.adc->r_adcsra != REG_ADCSRA) {
    sim_die("simavr's ADC registers are not where the ATmega2560 has them");
  }
  avr->io[AVR_DATA_TO_IO(REG_ADCL)].r.c = adc_read_l;
  avr->io[AVR_DATA_TO_IO(REG_ADCL)].r.param = &g;
  avr->io[AVR_DATA_TO_IO(REG_ADCH)].r.c = adc_read_h;
  avr->io[AVR_DATA_TO_IO(REG_ADCH)].r.param = &g;

  avr_irq_t* start = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER);
  start->flags = (uint8_t)(start->flags & ~IRQ_FLAG_FILTERED); /* same mux twice is two conversions */
  avr_irq_register_notify(start, on_adc_start, &g);
  avr_irq_t* done = &g.adc->adc.irq[AVR_INT_IRQ_PENDING];
  done->flags = (uint8_t)(done->flags & ~IRQ_FLAG_FILTERED);
  avr_irq_register_notify(done, on_adc_done, &g);
}

void adc_reset_state(void) {
  g.sample_pending = 0;
  g.result_code = 0;
  g.result_locked = 0;
}

static void adc_set(int ch, uint16_t mv) {
  if (g.mv[ch] != mv) {
    g.mv[ch] = mv;
    sim_trace_line(&g.trace, now_cycles(), "adc %d %u", ch, (unsigned)mv);
  }
}

int schedule_adc(uint64_t cycle, int ch, uint16_t mv) {
  if (cycle <= now_cycles()) {
    adc_set(ch, mv);
    return 0;
  }
  if (g.n_events >= MAX_EVENTS) {
    return -1;
  }
  size_t i = g.n_events;
  while (i > 0 && g.events[i - 1].cycle > cycle) { /* stable: same cycle keeps order */
    g.events[i] = g.events[i - 1];
    --i;
  }
  g.events[i].cycle = cycle;
  g.events[i].ch = (uint8_t)ch;
  g.events[i].mv = mv;
  g.n_events++;
  return 0;
}

void apply_due_events(void) {
  const uint64_t now = now_cycles();
  size_t n = 0;
  while (n < g.n_events && g.events[n].cycle <= now) {
    adc_set(g.events[n].ch, g.events[n].mv);
    ++n;
  }
  if (n > 0) {
    memmove(g.events, g.events + n, (g.n_events - n) * sizeof g.events[0]);
    g.n_events -= n;
  }
}

/* The virtual TeleHand's EEPROM: simavr's, with the raw 4096-byte image loaded from
 * and saved to the --eeprom file. */
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include <avr_eeprom.h>

#include "common/sim_util.h"
#include "telehand/telehand_sim.h"

/* simavr 1.6's EEPROM ioctls return -1 even when they worked, so the status says
 * nothing: the range is checked here instead. */
int eeprom_get(uint16_t addr, uint8_t* buf, uint32_t len) {
  if (len == 0 || (uint32_t)addr + len > EEPROM_BYTES) {
    return -1;
  }
  avr_eeprom_desc_t d = {.ee = buf, .offset = addr, .size = len};
  (void)avr_ioctl(g.avr, AVR_IOCTL_EEPROM_GET, &d);
  return 0;
}

int eeprom_set(uint16_t addr, uint8_t* buf, uint32_t len) {
  if (len == 0 || (uint32_t)addr + len > EEPROM_BYTES) {
    return -1;
  }
  avr_eeprom_desc_t d = {.ee = buf, .offset = addr, .size = len};
  (void)avr_ioctl(g.avr, AVR_IOCTL_EEPROM_SET, &d);
  return 0;
}

void eeprom_erase(void) {
  uint8_t ff[EEPROM_BYTES];
  memset(ff, 0xFF, sizeof ff);
  eeprom_set(0, ff, sizeof ff);
}

void eeprom_load(void) {
  eeprom_erase();
  if (g.eeprom_path == NULL) {
    return;
  }
  FILE* f = fopen(g.eeprom_path, "rb");
  if (f == NULL) {
    if (errno != ENOENT) {
      sim_die("cannot read EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
    }
    sim_info("EEPROM file '%s' does not exist yet: starting erased (0xFF)", g.eeprom_path);
    return;
  }
  uint8_t buf[EEPROM_BYTES];
  memset(buf, 0xFF, sizeof buf);
  const size_t n = fread(buf, 1, sizeof buf, f);
  if (fgetc(f) != EOF) {
    sim_info("EEPROM file '%s' is longer than %d bytes; the rest is ignored", g.eeprom_path, EEPROM_BYTES);
  }
  fclose(f);
  if (n < sizeof buf && g.verbose) {
    sim_info("EEPROM file '%s' has %zu bytes; the rest is erased (0xFF)", g.eeprom_path, n);
  }
  eeprom_set(0, buf, sizeof buf);
}

int eeprom_save(void) {
  if (g.eeprom_path == NULL) {
    return -1;
  }
  uint8_t buf[EEPROM_BYTES];
  if (eeprom_get(0, buf, sizeof buf) != 0) {
    return -1;
  }
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s.tmp%ld", g.eeprom_path, (long)getpid());
  FILE* f = fopen(tmp, "wb");
  if (f == NULL) {
    sim_info("cannot write EEPROM file '%s': %s", tmp, strerror(errno));
    return -1;
  }
  const size_t n = fwrite(buf, 1, sizeof buf, f);
  if (fclose(f) != 0 || n != sizeof buf || rename(tmp, g.eeprom_path) != 0) {
    sim_info("cannot write EEPROM file '%s': %s", g.eeprom_path, strerror(errno));
    unlink(tmp);
    return -1;
  }
  return 0;
}

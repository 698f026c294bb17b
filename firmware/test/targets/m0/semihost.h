/* ARM semihosting for the bare-metal Cortex-M0 images (QEMU -semihosting-config
 * enable=on,target=native). On ARMv6-M the trap is `bkpt 0xab`: r0 = operation,
 * r1 = argument (a value or a pointer to a parameter block), result in r0.
 * Usable from C and C++. */
#ifndef TILDE_M0_SEMIHOST_H
#define TILDE_M0_SEMIHOST_H

#include <stdint.h>

#define TILDE_SH_SYS_WRITEC 0x03u        /* r1 -> one char */
#define TILDE_SH_SYS_WRITE0 0x04u        /* r1 -> NUL-terminated string */
#define TILDE_SH_SYS_EXIT_EXTENDED 0x20u /* r1 -> {reason, subcode} */
#define TILDE_SH_ADP_STOPPED_APPLICATION_EXIT 0x20026u

static inline uint32_t tilde_semihost(uint32_t op, const void* arg) {
  uint32_t ret;
  /* GCC assembles Thumb-1 inline asm in divided syntax; switch for this block. */
  __asm__ volatile(
      ".syntax unified\n\t"
      "mov r0, %1\n\t"
      "mov r1, %2\n\t"
      "bkpt 0xab\n\t"
      "mov %0, r0\n\t"
      ".syntax divided"
      : "=r"(ret)
      : "r"(op), "r"(arg)
      : "r0", "r1", "memory");
  return ret;
}

static inline void tilde_semihost_putc(char c) { (void)tilde_semihost(TILDE_SH_SYS_WRITEC, &c); }

static inline void tilde_semihost_puts(const char* s) { (void)tilde_semihost(TILDE_SH_SYS_WRITE0, s); }

/* Ends the emulation; QEMU exits with `status` (SYS_EXIT_EXTENDED keeps the
 * subcode on 32-bit ARM, plain SYS_EXIT would only tell 0 from 1). Used where
 * newlib's exit() cannot be trusted (fault handlers). */
__attribute__((noreturn)) static inline void tilde_semihost_exit(uint32_t status) {
  const uint32_t block[2] = {TILDE_SH_ADP_STOPPED_APPLICATION_EXIT, status};
  (void)tilde_semihost(TILDE_SH_SYS_EXIT_EXTENDED, block);
  for (;;) {
  }
}

#endif

/* Bare-metal start-up for the Cortex-M0 images run in qemu-system-arm -M microbit.
 * Vector table + reset handler: copy .data from flash, zero .bss, open newlib's
 * semihosting stdio handles, run the C++ static constructors (the test registry
 * is built by them), call main() and hand its result to exit(), which newlib's
 * rdimon turns into a semihosting exit so QEMU's exit code is main's result.
 * Linked with -nostartfiles: newlib's rdimon-crt0 would take its stack and heap
 * from SYS_HEAPINFO, which QEMU only guesses for M-profile; this file takes them
 * from the linker script (m0.ld) instead. A fault ends the run with status 3. */
#include <stdint.h>
#include <stdlib.h>

#include "m0_runtime.h"
#include "semihost.h"

extern uint32_t __etext;         /* load address of .data in flash */
extern uint32_t __data_start__;
extern uint32_t __data_end__;
extern uint32_t __bss_start__;
extern uint32_t __bss_end__;
extern uint32_t __HeapBase;
extern uint32_t __StackTop;
extern uint32_t __StackLimit;
extern void* _sbrk(int incr);

extern int main(void);
extern void __libc_init_array(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);

/* -nostartfiles drops crti.o/crtbegin.o: supply what newlib and the C++
 * runtime expect from them. */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
void* __dso_handle __attribute__((weak)) = 0;

typedef void (*tilde_vector_fn)(void);

typedef struct {
  uint32_t* initial_sp;
  tilde_vector_fn handlers[15 + 32]; /* 15 system exceptions + 32 IRQs (nRF51) */
} tilde_vector_table;

__attribute__((section(".isr_vector"), used)) const tilde_vector_table tilde_vectors = {
    &__StackTop,
    {
        Reset_Handler,     /* 1  Reset */
        Default_Handler,   /* 2  NMI */
        HardFault_Handler, /* 3  HardFault */
        0, 0, 0, 0, 0, 0, 0, /* 4..10 reserved on ARMv6-M */
        Default_Handler,   /* 11 SVCall */
        0, 0,              /* 12..13 reserved */
        Default_Handler,   /* 14 PendSV */
        Default_Handler,   /* 15 SysTick */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    },
};

static const uint32_t kStackPaint = 0x5AA5C33Cu;

uint32_t tilde_m0_stack_reserve(void) {
  return (uint32_t)((uintptr_t)&__StackTop - (uintptr_t)&__StackLimit);
}

uint32_t tilde_m0_stack_high_water(void) {
  const uint32_t* p = (const uint32_t*)_sbrk(0); /* heap end: paint starts above it */
  if (p < &__HeapBase) {
    p = &__HeapBase;
  }
  while (p < &__StackTop && *p == kStackPaint) {
    ++p;
  }
  return (uint32_t)((uintptr_t)&__StackTop - (uintptr_t)p);
}

__attribute__((noreturn)) void Reset_Handler(void) {
  const uint32_t* src = &__etext;
  for (uint32_t* dst = &__data_start__; dst < &__data_end__;) {
    *dst++ = *src++;
  }
  for (uint32_t* dst = &__bss_start__; dst < &__bss_end__;) {
    *dst++ = 0u;
  }
  /* Paint the free RAM up to just below the current stack pointer. */
  uint32_t* sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (uint32_t* p = &__HeapBase; p < sp - 16; ++p) {
    *p = kStackPaint;
  }
  initialise_monitor_handles();
  __libc_init_array();
  exit(main());
}

__attribute__((noreturn)) void HardFault_Handler(void) {
  tilde_semihost_puts("\n*** HardFault on the emulated Cortex-M0\n");
  tilde_semihost_exit(3u);
}

__attribute__((noreturn)) void Default_Handler(void) {
  tilde_semihost_puts("\n*** unexpected exception on the emulated Cortex-M0\n");
  tilde_semihost_exit(3u);
}

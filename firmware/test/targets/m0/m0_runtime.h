/* Services of startup.c for the Cortex-M0 images. */
#ifndef TILDE_M0_RUNTIME_H
#define TILDE_M0_RUNTIME_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Stack bytes reserved by m0.ld (__stack_size). */
uint32_t tilde_m0_stack_reserve(void);
/* Deepest stack use so far, in bytes: startup.c paints the free RAM between the
 * heap and the stack, this finds the lowest word that is no longer paint. */
uint32_t tilde_m0_stack_high_water(void);

#ifdef __cplusplus
}
#endif

#endif

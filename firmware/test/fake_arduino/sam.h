// Compile-only stand-in for the SAMD21 CMSIS header: the NVM controller registers
// the Feather's flash storage uses, with the datasheet's names and values.
#pragma once

#include <stdint.h>

struct FakeNvmctrl {
  union {
    struct {
      uint32_t reg;
    } CTRLA;
  };
  union {
    struct {
      uint32_t MANW : 1;
    } bit;
  } CTRLB;
  struct {
    uint32_t reg;
  } ADDR;
  union {
    struct {
      uint8_t READY : 1;
    } bit;
  } INTFLAG;
};

#define NVMCTRL (reinterpret_cast<volatile FakeNvmctrl*>(0x41004000UL))
#define NVMCTRL_CTRLA_CMDEX_KEY (0xA5UL << 8)
#define NVMCTRL_CTRLA_CMD_ER 0x02UL
#define NVMCTRL_CTRLA_CMD_WP 0x04UL
#define NVMCTRL_CTRLA_CMD_PBC 0x44UL

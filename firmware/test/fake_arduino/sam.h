// Compile-only stand-in for the SAMD21 CMSIS header: the NVM controller and USB
// endpoint registers the Feather's hardware files (samd_flash.cpp, samd_hw.cpp) use,
// with the datasheet's names and values. Those files are never run on the host: the
// board-layer test links fakes in their place (firmware/test/feather/fake_samd.cpp).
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

struct FakeUsbDeviceEndpoint {
  union {
    struct {
      uint8_t : 6;
      uint8_t BK0RDY : 1;
      uint8_t BK1RDY : 1;
    } bit;
    uint8_t reg;
  } EPSTATUS;
};
struct FakeUsb {
  struct {
    FakeUsbDeviceEndpoint DeviceEndpoint[8];
  } DEVICE;
};

#define USB (reinterpret_cast<volatile FakeUsb*>(0x41005000UL))

// FlashStorage's hardware half: the rows in the image and the NVM controller
// sequence that rewrites one (flash_storage.hpp has the rest).
#include <sam.h>

#include "flash_storage.hpp"

namespace tilde {
namespace feather {

namespace {

void wait() {
  while (NVMCTRL->INTFLAG.bit.READY == 0U) {
  }
}

}  // namespace

// The storage rows, row-aligned; zero in a fresh image, which reads as no record.
__attribute__((aligned(kRowBytes), used)) const uint8_t kFlashArea[kFlashBytes] = {};

const uint8_t* FlashStorage::area() {
  // The NVM controller rewrites this "const" data: hide it from constant folding.
  const uint8_t* p = kFlashArea;
  __asm__ volatile("" : "+r"(p));
  return p;
}

void FlashStorage::program_row(const uint8_t* dst) {
  NVMCTRL->CTRLB.bit.MANW = 1;
  wait();
  NVMCTRL->ADDR.reg = static_cast<uint32_t>(reinterpret_cast<uintptr_t>(dst) / 2U);  // 16-bit word address
  NVMCTRL->CTRLA.reg = NVMCTRL_CTRLA_CMDEX_KEY | NVMCTRL_CTRLA_CMD_ER;
  wait();
  for (size_t page = 0; page < kRowBytes / kPageBytes; ++page) {
    NVMCTRL->CTRLA.reg = NVMCTRL_CTRLA_CMDEX_KEY | NVMCTRL_CTRLA_CMD_PBC;
    wait();
    volatile uint32_t* out = reinterpret_cast<volatile uint32_t*>(const_cast<uint8_t*>(dst + page * kPageBytes));
    for (size_t w = 0; w < kPageBytes / 4U; ++w) {
      uint32_t v = 0;
      memcpy(&v, row_ + page * kPageBytes + 4U * w, 4);
      out[w] = v;
    }
    NVMCTRL->ADDR.reg = static_cast<uint32_t>(reinterpret_cast<uintptr_t>(dst + page * kPageBytes) / 2U);
    NVMCTRL->CTRLA.reg = NVMCTRL_CTRLA_CMDEX_KEY | NVMCTRL_CTRLA_CMD_WP;
    wait();
  }
}

}  // namespace feather
}  // namespace tilde

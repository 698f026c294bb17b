#include "samd_hw.hpp"

#include <Arduino.h>  // sam.h (USB registers) and the core's CDC_ENDPOINT_IN

namespace tilde {
namespace feather {

void read_serial_words(uint32_t (&words)[4]) {
  // One word apart from the other three.
  words[0] = *reinterpret_cast<const volatile uint32_t*>(0x0080A00CUL);
  words[1] = *reinterpret_cast<const volatile uint32_t*>(0x0080A040UL);
  words[2] = *reinterpret_cast<const volatile uint32_t*>(0x0080A044UL);
  words[3] = *reinterpret_cast<const volatile uint32_t*>(0x0080A048UL);
}

bool usb_tx_pending() {
  // BK1RDY: set when the core arms the bank, cleared by the hardware once the host
  // has taken the packet (and by the core's initEP() at configuration). Only the
  // firmware sets it, so a clear bank cannot turn busy before our next write.
  return USB->DEVICE.DeviceEndpoint[CDC_ENDPOINT_IN].EPSTATUS.bit.BK1RDY != 0U;
}

}  // namespace feather
}  // namespace tilde

// The board layer's own reads of SAMD21 hardware addresses (samd_hw.cpp), behind
// functions so that a host test can link fakes in their place and run main.cpp.
#pragma once

#include <stdint.h>

namespace tilde {
namespace feather {

// The four words of the SAMD21's 128-bit serial number (datasheet 10.3.3).
void read_serial_words(uint32_t (&words)[4]);

// True while the USB CDC IN bank holds a packet the host has not taken yet. A
// Serial.write() then would spin up to 70 ms for it and fail (the core's
// USBDeviceClass::send()), so the loop does not write until the host has read.
bool usb_tx_pending();

}  // namespace feather
}  // namespace tilde

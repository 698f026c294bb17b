// The reference DeltaHand build: which chip, address, input and motor port each of
// the 12 actuators uses, and the Feather pins. The one definition of this wiring:
// the Feather main loop and the virtual DeltaHand both include it. No Arduino header.
//
// Actuators are numbered 0..11, three per finger (finger f has 3f..3f+2).
#pragma once

#include <stdint.h>

#include "drivers/adc_bank.hpp"
#include "drivers/motor_bank.hpp"

namespace tilde {
namespace board {

// I2C addresses: motor FeatherWings (PCA9685) and ADS1015s, by board/chip index.
constexpr uint8_t kMotorAddr[drivers::kMotorBoards] = {0x60, 0x61, 0x62};
constexpr uint8_t kAdcAddr[drivers::kAdcChips] = {0x48, 0x49, 0x4A};

// Actuator j -> motor (board index into kMotorAddr, port 1..4).
// Reference: (0x62,1) (0x62,2) (0x60,1) | (0x60,2) (0x61,1) (0x61,2) |
//            (0x61,3) (0x61,4) (0x60,3) | (0x60,4) (0x62,3) (0x62,4)
constexpr drivers::MotorPort kMotorMap[drivers::kMotors] = {
    {2, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 1}, {1, 2},
    {1, 3}, {1, 4}, {0, 3}, {0, 4}, {2, 3}, {2, 4},
};

// Actuator j -> ADC (chip index into kAdcAddr, input 0..3).
// Reference: (0x4A,0) (0x4A,1) (0x49,0) | (0x49,1) (0x48,0) (0x48,1) |
//            (0x48,2) (0x48,3) (0x49,2) | (0x49,3) (0x4A,2) (0x4A,3)
constexpr drivers::AdcChannel kAdcMap[drivers::kAdcJoints] = {
    {2, 0}, {2, 1}, {1, 0}, {1, 1}, {0, 0}, {0, 1},
    {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 2}, {2, 3},
};

// Motor PWM frequency. 1.6 kHz is the PCA9685's highest (prescaler 3).
constexpr uint16_t kPwmHz = 1600;

// Feather M0 pins: I2C on SDA (20) / SCL (21); the twin UART (Serial1) on RX 0 / TX 1;
// the red LED on 13 (lit while a fault is latched).
constexpr uint8_t kPinTwinRx = 0;
constexpr uint8_t kPinTwinTx = 1;
constexpr uint8_t kPinLed = 13;

}  // namespace board
}  // namespace tilde

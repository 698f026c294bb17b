// TeleHand (Arduino Mega 2560) firmware entry point. Minimal placeholder that
// proves the sketch builds and links against the Arduino AVR core; the real
// firmware replaces this body.
#include <Arduino.h>

void setup() { Serial.begin(1000000); }

void loop() {}

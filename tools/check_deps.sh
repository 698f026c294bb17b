#!/usr/bin/env bash
# Fails early, naming what is missing, when the system toolchains are not installed.
set -u
missing=()
for tool in cmake ninja g++ clang++ avr-g++ avr-size arm-none-eabi-g++ qemu-system-arm pkg-config python3; do
  command -v "$tool" > /dev/null || missing+=("$tool")
done
[ -f /usr/include/doctest/doctest.h ] || missing+=("doctest-dev")
pkg-config --exists simavr 2> /dev/null || [ -f /usr/include/simavr/sim_avr.h ] || missing+=("libsimavr-dev")
[ -d /usr/share/arduino/hardware/arduino/avr/cores/arduino ] || missing+=("arduino-core-avr")
if [ ${#missing[@]} -gt 0 ]; then
  echo "missing system packages/tools: ${missing[*]}" >&2
  echo "install them with: sudo .ci/install-deps   (Debian 12)" >&2
  exit 1
fi

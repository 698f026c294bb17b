#!/usr/bin/env bash
# The Debian packages each job needs and why: the one list. `make demo` and `make test`
# run this first; it installs what is missing (through sudo when not root), saying what
# and why, and does nothing when all is there.
#   tools/system_deps.sh demo|test           install the missing packages of that job
#   tools/system_deps.sh demo|test --check   only report (exit 1 when some are missing)
# TILDE_NO_INSTALL=1 turns every run into --check (for machines you manage yourself).
set -euo pipefail

job=${1:-}
check=0
[ "${2:-}" = "--check" ] && check=1
[ "${TILDE_NO_INSTALL:-0}" = 1 ] && check=1
case "$job" in
  demo | test) ;;
  *) echo "usage: $0 demo|test [--check]" >&2; exit 2 ;;
esac

# package                         jobs        why
table='
build-essential                   demo,test   g++ and make for the host builds (simulators, unit tests)
cmake                             demo,test   configures every firmware build (CMakeLists.txt)
ninja-build                       demo,test   runs the CMake builds
pkg-config                        demo,test   finds simavr and libelf for the virtual TeleHand
python3-venv                      demo,test   the project venv (.venv) with the pinned Python packages
doctest-dev                       demo,test   the native unit tests (the native CMake tree needs it to configure)
gcc-avr                           demo,test   builds the real TeleHand image for the Mega 2560
avr-libc                          demo,test   the C library of the TeleHand image
arduino-core-avr                  demo,test   the Arduino AVR core the TeleHand image links against
simavr                            demo,test   runs the real TeleHand image (the virtual TeleHand)
libsimavr-dev                     demo,test   the virtual TeleHand harness links libsimavr
libelf-dev                        demo,test   libsimavr loads the ELF through libelf
libegl1                           demo,test   MuJoCo renders the in-hand camera with EGL (MUJOCO_GL=egl)
libegl-mesa0                      demo,test   EGL on the CPU (Mesa) for MuJoCo
libgl1-mesa-dri                   demo,test   Mesa software rendering for MuJoCo
gcc-arm-none-eabi                 test        the firmware core and its tests for the Cortex-M0
libnewlib-arm-none-eabi           test        the C library of the Cortex-M0 test image
libstdc++-arm-none-eabi-newlib    test        C++ headers of the Cortex-M0 test image
qemu-system-arm                   test        runs the Cortex-M0 test image (-M microbit)
clang                             test        the libFuzzer harness of the frame decoder
libclang-rt-14-dev                test        libFuzzer and the sanitizers for clang
'

missing=()
whys=()
while read -r pkg jobs why; do
  [ -n "$pkg" ] || continue
  [[ ",$jobs," == *",$job,"* ]] || continue
  if ! dpkg-query -W -f='${Status}' "$pkg" 2> /dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
    whys+=("$(printf '  %-32s %s' "$pkg" "$why")")
  fi
done <<< "$table"

[ ${#missing[@]} -eq 0 ] && exit 0

if ! command -v dpkg-query > /dev/null || ! command -v apt-get > /dev/null; then
  echo "system_deps: this is not a Debian-like system; install the equivalents of:" >&2
  printf '%s\n' "${whys[@]}" >&2
  exit 1
fi
if [ $check = 1 ]; then
  echo "system_deps: the $job job needs these Debian packages, not installed:" >&2
  printf '%s\n' "${whys[@]}" >&2
  echo "install them with: sudo apt-get install ${missing[*]}   (or run without TILDE_NO_INSTALL)" >&2
  exit 1
fi

echo "system_deps: installing ${#missing[@]} Debian packages that \`make $job\` needs:"
printf '%s\n' "${whys[@]}"
sudo=()
if [ "$(id -u)" != 0 ]; then
  if ! command -v sudo > /dev/null; then
    echo "system_deps: not root and no sudo: install them as root: apt-get install ${missing[*]}" >&2
    exit 1
  fi
  echo "system_deps: through sudo (you may be asked for your password)"
  sudo=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo[@]}" apt-get update -q
"${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"

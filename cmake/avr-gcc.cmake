# Toolchain file: ATmega2560 (Arduino Mega 2560) with Debian's gcc-avr 5.4 + avr-libc.
#   cmake -S . -B build/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/avr-gcc.cmake
# Only target-wide code-generation flags live here. Warnings (TILDE_WARNINGS,
# -Werror) are applied per target to our own sources, never to the Arduino core.
# Caveat: avr-g++ ships no libstdc++ (no <cstdint>, <array>, <type_traits>...),
# and GCC 5.4's -std=c++1z is C++14 plus a few extras: portable code must stick
# to <stdint.h>/<string.h>/<stddef.h> and C++14 language features.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR avr)
set(CMAKE_CROSSCOMPILING ON)

set(TILDE_AVR_MCU atmega2560 CACHE STRING "avr-gcc -mmcu value")
set(TILDE_AVR_F_CPU 16000000L CACHE STRING "CPU clock (F_CPU)")
set(TILDE_TARGET avr CACHE STRING "Tilde build target (native|avr|m0)" FORCE)

find_program(CMAKE_C_COMPILER avr-gcc REQUIRED)
find_program(CMAKE_CXX_COMPILER avr-g++ REQUIRED)
find_program(CMAKE_ASM_COMPILER avr-gcc)
# gcc-ar/gcc-ranlib understand -flto objects (needed for the Arduino core archive).
find_program(CMAKE_AR avr-gcc-ar REQUIRED)
find_program(CMAKE_RANLIB avr-gcc-ranlib REQUIRED)
find_program(TILDE_AVR_SIZE avr-size REQUIRED)
find_program(TILDE_AVR_OBJCOPY avr-objcopy REQUIRED)

# Compiler checks would try to link a hosted program; a static library is enough.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# -gdwarf-2: avr-gcc 5.4's plain -g emits stabs. The TeleHand's own flags (-O2, LTO, no
# switch tables in RAM) are in firmware/build_flags.json, shared with PlatformIO.
set(_tilde_avr_common "-mmcu=${TILDE_AVR_MCU} -DF_CPU=${TILDE_AVR_F_CPU} -Os -gdwarf-2 -ffunction-sections -fdata-sections")
set(CMAKE_C_FLAGS_INIT "${_tilde_avr_common}")
set(CMAKE_ASM_FLAGS_INIT "${_tilde_avr_common}")
set(CMAKE_CXX_FLAGS_INIT "${_tilde_avr_common} -fno-exceptions -fno-rtti -fno-threadsafe-statics -DDECIMAL_DIG=9")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-mmcu=${TILDE_AVR_MCU} -Wl,--gc-sections")

# Size-optimised: -Os is in the base flags, and the default configuration is
# MinSizeRel (GNU's Release would append -O3). Debug info costs no flash.
# Note: -DCMAKE_C(XX)_FLAGS=... replaces these defaults (-mmcu included); add
# extra flags through CMAKE_C(XX)_FLAGS_MINSIZEREL or the targets instead.
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE MinSizeRel CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXECUTABLE_SUFFIX .elf)
set(CMAKE_EXECUTABLE_SUFFIX_C .elf)
set(CMAKE_EXECUTABLE_SUFFIX_CXX .elf)

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)

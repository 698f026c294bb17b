# Toolchain file: Cortex-M0/M0+ (ARMv6-M, Thumb) with Debian's gcc-arm-none-eabi + newlib.
#   cmake -S . -B build/m0 -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake
# The images run bare-metal in qemu-system-arm -M microbit (an nRF51, Cortex-M0).
# -mcpu=cortex-m0plus emits ARMv6-M code, the same instruction set as the M0, so the
# code measured here is the code the Feather M0 (SAMD21, M0+) would run.
# Only target-wide code-generation flags live here. Warnings (TILDE_WARNINGS,
# -Werror) are applied per target to our own sources. Semihosting
# (--specs=rdimon.specs) is added per image in firmware/test/targets/m0.
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_CROSSCOMPILING ON)

set(TILDE_TARGET m0 CACHE STRING "Tilde build target (native|avr|m0)" FORCE)

find_program(CMAKE_C_COMPILER arm-none-eabi-gcc REQUIRED)
find_program(CMAKE_CXX_COMPILER arm-none-eabi-g++ REQUIRED)
find_program(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
find_program(TILDE_ARM_SIZE arm-none-eabi-size REQUIRED)
find_program(TILDE_ARM_OBJDUMP arm-none-eabi-objdump)
find_program(TILDE_ARM_NM arm-none-eabi-nm)

# Compiler checks would try to link a hosted program; a static library is enough.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# Same code generation as PlatformIO's SAMD (Feather M0) build: -Os, per-function
# sections, no exceptions/RTTI. -g costs no flash.
set(_tilde_m0_common "-mcpu=cortex-m0plus -mthumb -Os -g -ffunction-sections -fdata-sections")
set(CMAKE_C_FLAGS_INIT "${_tilde_m0_common}")
set(CMAKE_ASM_FLAGS_INIT "${_tilde_m0_common}")
set(CMAKE_CXX_FLAGS_INIT "${_tilde_m0_common} -fno-exceptions -fno-rtti -fno-threadsafe-statics")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-mcpu=cortex-m0plus -mthumb --specs=nano.specs -Wl,--gc-sections")

# Size-optimised: -Os is in the base flags, and the default configuration is
# MinSizeRel (GNU's Release would append -O3).
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE MinSizeRel CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXECUTABLE_SUFFIX .elf)
set(CMAKE_EXECUTABLE_SUFFIX_C .elf)
set(CMAKE_EXECUTABLE_SUFFIX_CXX .elf)

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)

# Helpers shared by every ATmega2560 image (test image, TeleHand sketch).
include_guard(GLOBAL)

set(TILDE_AVR_RAM_BYTES 8192 CACHE STRING "ATmega2560 SRAM size")
set(TILDE_AVR_FLASH_BYTES 253952 CACHE STRING "ATmega2560 flash usable next to the 8 KB stk500v2 bootloader")
set(TILDE_AVR_RAM_MAX_PERCENT 75 CACHE STRING "Fail the link when static RAM (.data+.bss) exceeds this % of SRAM")

# tilde_avr_image(<target>): name the output <target>.elf, write <target>.hex next
# to it, and after every link print flash/RAM use (avr-size -C) and fail the
# build when static RAM is over budget.
function(tilde_avr_image target)
  set_target_properties(${target} PROPERTIES SUFFIX ".elf")
  target_link_options(${target} PRIVATE "-Wl,-Map=$<TARGET_FILE_DIR:${target}>/${target}.map")
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND ${CMAKE_COMMAND}
      -DELF=$<TARGET_FILE:${target}>
      -DSIZE=${TILDE_AVR_SIZE}
      -DMCU=${TILDE_AVR_MCU}
      -DRAM_BYTES=${TILDE_AVR_RAM_BYTES}
      -DFLASH_BYTES=${TILDE_AVR_FLASH_BYTES}
      -DRAM_MAX_PERCENT=${TILDE_AVR_RAM_MAX_PERCENT}
      -P ${CMAKE_SOURCE_DIR}/cmake/avr_size.cmake
    COMMAND ${TILDE_AVR_OBJCOPY} -O ihex -R .eeprom
      $<TARGET_FILE:${target}> $<TARGET_FILE_DIR:${target}>/${target}.hex
    VERBATIM)
endfunction()

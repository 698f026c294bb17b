# Post-link size report and RAM budget for AVR images. Run with cmake -P:
#   cmake -DELF=x.elf -DSIZE=avr-size -DMCU=atmega2560 -DRAM_BYTES=8192
#         -DFLASH_BYTES=253952 -DRAM_MAX_PERCENT=75 -P avr_size.cmake
# Prints flash (.text+.data) and static RAM (.data+.bss+.noinit) and fails when
# static RAM exceeds RAM_MAX_PERCENT of RAM_BYTES (the rest is stack headroom).
foreach(_v ELF SIZE MCU RAM_BYTES FLASH_BYTES RAM_MAX_PERCENT)
  if(NOT DEFINED ${_v})
    message(FATAL_ERROR "avr_size.cmake: -D${_v}=... is required")
  endif()
endforeach()

execute_process(COMMAND ${SIZE} -C --mcu=${MCU} ${ELF}
  OUTPUT_VARIABLE _out RESULT_VARIABLE _rc)
if(NOT _rc EQUAL 0)
  message(FATAL_ERROR "avr_size.cmake: ${SIZE} failed on ${ELF}")
endif()
string(REGEX MATCH "Program: *([0-9]+) bytes" _m "${_out}")
set(_flash ${CMAKE_MATCH_1})
string(REGEX MATCH "Data: *([0-9]+) bytes" _m "${_out}")
set(_ram ${CMAKE_MATCH_1})
if(_flash STREQUAL "" OR _ram STREQUAL "")
  message(FATAL_ERROR "avr_size.cmake: cannot parse avr-size output:\n${_out}")
endif()

math(EXPR _ram_limit "${RAM_BYTES} * ${RAM_MAX_PERCENT} / 100")
math(EXPR _ram_pct10 "${_ram} * 1000 / ${RAM_BYTES}")
math(EXPR _flash_pct10 "${_flash} * 1000 / ${FLASH_BYTES}")
math(EXPR _ram_pct "${_ram_pct10} / 10")
math(EXPR _ram_pctd "${_ram_pct10} % 10")
math(EXPR _flash_pct "${_flash_pct10} / 10")
math(EXPR _flash_pctd "${_flash_pct10} % 10")
math(EXPR _stack "${RAM_BYTES} - ${_ram}")
get_filename_component(_name ${ELF} NAME)
message("${_name}: flash ${_flash} B of ${FLASH_BYTES} (${_flash_pct}.${_flash_pctd}%), "
        "static RAM ${_ram} B of ${RAM_BYTES} (${_ram_pct}.${_ram_pctd}%), "
        "${_stack} B left for stack/heap; RAM budget ${_ram_limit} B (${RAM_MAX_PERCENT}%)")
if(_ram GREATER _ram_limit)
  file(REMOVE ${ELF})  # so the next build relinks and checks again
  message(FATAL_ERROR "${_name}: static RAM ${_ram} B exceeds the budget of ${_ram_limit} B "
                      "(${RAM_MAX_PERCENT}% of ${RAM_BYTES}). Move constant tables to flash (PROGMEM) "
                      "or shrink buffers.")
endif()
if(_flash GREATER FLASH_BYTES)
  file(REMOVE ${ELF})
  message(FATAL_ERROR "${_name}: flash ${_flash} B exceeds ${FLASH_BYTES} B")
endif()

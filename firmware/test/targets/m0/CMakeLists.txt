# Cortex-M0 images, run bare-metal in qemu-system-arm -M microbit with semihosting.
#   tilde_tests_m0.elf  the portable core + its unit tests under the tiny runner
#                       (firmware/test/check_runner.cpp); exit status = result
#   tilde_bench_m0.elf  instruction-count benchmarks (bench_main.cpp), counted by
#                       tools/m0_count.py with a QEMU TCG plugin
#   tools/run_m0_tests.sh               build + run the tests
#   tools/run_m0_tests.sh --expect-fail proves a failing CHECK fails the run
enable_language(C)

option(TILDE_FORCE_FAIL "Add a deliberately failing test case (CI self-check)" OFF)

# Build what exists: the common sources are still being written. A missing file
# is reported, not silently skipped.
function(tilde_m0_existing out_var)
  set(_found)
  set(_missing)
  foreach(_src IN LISTS ARGN)
    if(EXISTS ${_src})
      list(APPEND _found ${_src})
    else()
      list(APPEND _missing ${_src})
    endif()
  endforeach()
  if(_missing)
    # Re-run CMake when files appear in (or vanish from) these folders.
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
      ${TILDE_ROOT}/firmware/common/protocol ${TILDE_ROOT}/firmware/test)
    list(REMOVE_DUPLICATES _missing)
    list(JOIN _missing "\n  " _missing_text)
    message(WARNING "M0 images: these listed sources do not exist yet and are left out:\n  ${_missing_text}")
  endif()
  set(${out_var} ${_found} PARENT_SCOPE)
endfunction()

tilde_m0_existing(_tilde_m0_common ${TILDE_COMMON_SOURCES})
tilde_m0_existing(_tilde_m0_tests ${TILDE_COMMON_TEST_SOURCES})

# Start-up, linker script and semihosting: shared by both images.
set(TILDE_M0_LD ${CMAKE_CURRENT_SOURCE_DIR}/m0.ld)
function(tilde_m0_image target)
  target_sources(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/startup.c)
  target_include_directories(${target} PRIVATE
    ${TILDE_COMMON_INCLUDE} ${TILDE_TEST_INCLUDE} ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${target} PRIVATE ${TILDE_WARNINGS})
  target_link_options(${target} PRIVATE
    -nostartfiles --specs=rdimon.specs
    -T${TILDE_M0_LD}
    -Wl,-Map=$<TARGET_FILE_DIR:${target}>/${target}.map
    -Wl,--print-memory-usage)
  set_property(TARGET ${target} APPEND PROPERTY LINK_DEPENDS ${TILDE_M0_LD})
  add_custom_command(TARGET ${target} POST_BUILD
    COMMAND ${TILDE_ARM_SIZE} $<TARGET_FILE:${target}>
    VERBATIM)
endfunction()

add_executable(tilde_tests_m0
  ${_tilde_m0_common}
  ${_tilde_m0_tests}
  ${TILDE_ROOT}/firmware/test/check_runner.cpp
  main.cpp
)
if(TILDE_FORCE_FAIL)
  target_sources(tilde_tests_m0 PRIVATE ${TILDE_ROOT}/firmware/test/targets/force_fail.cpp)
endif()
tilde_m0_image(tilde_tests_m0)

add_executable(tilde_bench_m0
  ${_tilde_m0_common}
  bench.cpp
  bench_main.cpp
)
tilde_m0_image(tilde_bench_m0)

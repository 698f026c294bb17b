# Reads firmware/build_flags.json (the one definition of the flags for our firmware
# sources, shared with PlatformIO's tools/pio_build_flags.py) into CMake variables:
#   TILDE_WARNINGS                   warnings for every target's own sources
#   TILDE_CXX_EXTENSIONS             ON for a gnu++ standard
#   TILDE_ARCH_<arch>_COMPILE        flags for every image of a chip (avr, samd)
#   TILDE_BOARD_<board>_COMPILE      per-board compile flags (telehand, deltahand)
#   TILDE_BOARD_<board>_LINK         per-board link flags
#   tilde_arch_flags(<target> <arch>)    warnings + a chip's flags on a target (test images)
#   tilde_board_flags(<target> <board>)  warnings + the board's chip, compile, link and per-file flags
include_guard(GLOBAL)

set(_tilde_flags_file ${CMAKE_CURRENT_LIST_DIR}/../firmware/build_flags.json)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_tilde_flags_file})
file(READ ${_tilde_flags_file} _tilde_flags_json)

# The JSON array at <path...> as a CMake list.
function(_tilde_json_list out)
  string(JSON _n LENGTH "${_tilde_flags_json}" ${ARGN})
  set(_items)
  if(_n GREATER 0)
    math(EXPR _last "${_n} - 1")
    foreach(_i RANGE ${_last})
      string(JSON _v GET "${_tilde_flags_json}" ${ARGN} ${_i})
      list(APPEND _items "${_v}")
    endforeach()
  endif()
  set(${out} "${_items}" PARENT_SCOPE)
endfunction()

_tilde_json_list(TILDE_WARNINGS warnings)
string(JSON _tilde_std GET "${_tilde_flags_json}" cxx_std)
if(_tilde_std MATCHES "^gnu")
  set(TILDE_CXX_EXTENSIONS ON)
else()
  set(TILDE_CXX_EXTENSIONS OFF)
endif()
string(JSON _tilde_narch LENGTH "${_tilde_flags_json}" arch)
math(EXPR _tilde_last "${_tilde_narch} - 1")
foreach(_i RANGE ${_tilde_last})
  string(JSON _a MEMBER "${_tilde_flags_json}" arch ${_i})
  _tilde_json_list(TILDE_ARCH_${_a}_COMPILE arch ${_a} compile)
endforeach()
string(JSON _tilde_nboards LENGTH "${_tilde_flags_json}" boards)
math(EXPR _tilde_last "${_tilde_nboards} - 1")
foreach(_i RANGE ${_tilde_last})
  string(JSON _b MEMBER "${_tilde_flags_json}" boards ${_i})
  _tilde_json_list(TILDE_BOARD_${_b}_COMPILE boards ${_b} compile)
  _tilde_json_list(TILDE_BOARD_${_b}_LINK boards ${_b} link)
endforeach()

function(tilde_arch_flags target arch)
  target_compile_options(${target} PRIVATE ${TILDE_WARNINGS} ${TILDE_ARCH_${arch}_COMPILE})
endfunction()

# Compile and link flags of <board> on <target>, and its per-file flags for sources
# under firmware/ (the JSON's "files" keys are relative to firmware/).
function(tilde_board_flags target board)
  string(JSON _arch GET "${_tilde_flags_json}" boards ${board} arch)
  target_compile_options(${target} PRIVATE ${TILDE_WARNINGS} ${TILDE_ARCH_${_arch}_COMPILE}
                         ${TILDE_BOARD_${board}_COMPILE})
  target_link_options(${target} PRIVATE ${TILDE_BOARD_${board}_LINK})
  string(JSON _n LENGTH "${_tilde_flags_json}" boards ${board} files)
  if(_n GREATER 0)
    math(EXPR _last "${_n} - 1")
    foreach(_i RANGE ${_last})
      string(JSON _f MEMBER "${_tilde_flags_json}" boards ${board} files ${_i})
      _tilde_json_list(_flags boards ${board} files ${_f} flags)
      set_property(SOURCE ${CMAKE_SOURCE_DIR}/firmware/${_f} TARGET_DIRECTORY ${target}
                   APPEND PROPERTY COMPILE_OPTIONS ${_flags})
    endforeach()
  endif()
endfunction()

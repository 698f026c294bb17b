# The portable core and its unit tests: one list, used by every target.
set(TILDE_ROOT ${CMAKE_CURRENT_LIST_DIR}/..)
set(TILDE_COMMON_INCLUDE ${TILDE_ROOT}/firmware/common)
set(TILDE_COMMON_SOURCES
  ${TILDE_ROOT}/firmware/common/protocol/crc16.cpp
  ${TILDE_ROOT}/firmware/common/protocol/cobs.cpp
  ${TILDE_ROOT}/firmware/common/protocol/frame.cpp
  ${TILDE_ROOT}/firmware/common/storage/record.cpp
  ${TILDE_ROOT}/firmware/common/sampling/slider_filter.cpp
  ${TILDE_ROOT}/firmware/common/telehand/telehand_config.cpp
  ${TILDE_ROOT}/firmware/common/telehand/telehand_app.cpp
  ${TILDE_ROOT}/firmware/common/control/pid.cpp
)
set(TILDE_TEST_INCLUDE ${TILDE_ROOT}/firmware/test)
set(TILDE_COMMON_TEST_SOURCES
  ${TILDE_ROOT}/firmware/test/test_crc16.cpp
  ${TILDE_ROOT}/firmware/test/test_cobs.cpp
  ${TILDE_ROOT}/firmware/test/test_frame.cpp
  ${TILDE_ROOT}/firmware/test/test_messages.cpp
  ${TILDE_ROOT}/firmware/test/test_golden.cpp
  ${TILDE_ROOT}/firmware/test/test_tx_queue.cpp
  ${TILDE_ROOT}/firmware/test/test_slider_filter.cpp
  ${TILDE_ROOT}/firmware/test/test_telehand.cpp
  ${TILDE_ROOT}/firmware/test/test_pid.cpp
)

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
  ${TILDE_ROOT}/firmware/common/drivers/bus_time.cpp
  ${TILDE_ROOT}/firmware/common/drivers/ads1015.cpp
  ${TILDE_ROOT}/firmware/common/drivers/adc_bank.cpp
  ${TILDE_ROOT}/firmware/common/drivers/pca9685.cpp
  ${TILDE_ROOT}/firmware/common/drivers/motor_bank.cpp
  ${TILDE_ROOT}/firmware/common/control/controller.cpp
  ${TILDE_ROOT}/firmware/common/deltahand/deltahand_config.cpp
  ${TILDE_ROOT}/firmware/common/deltahand/deltahand_app.cpp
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
  ${TILDE_ROOT}/firmware/test/test_board_services.cpp
  ${TILDE_ROOT}/firmware/test/test_pid.cpp
  ${TILDE_ROOT}/firmware/test/test_controller.cpp
)
# Host-only register-level chip models (the virtual DeltaHand's I2C bus and chips).
set(TILDE_SIM_INCLUDE ${TILDE_ROOT}/firmware/sim)
set(TILDE_SIM_MODEL_SOURCES
  ${TILDE_ROOT}/firmware/sim/models/sim_i2c_bus.cpp
  ${TILDE_ROOT}/firmware/sim/models/ads1015_model.cpp
  ${TILDE_ROOT}/firmware/sim/models/pca9685_model.cpp
  ${TILDE_ROOT}/firmware/sim/models/actuator_plant.cpp
)
# Native-only tests of the drivers against the models (software in the loop).
set(TILDE_SIL_TEST_SOURCES
  ${TILDE_ROOT}/firmware/test/sil/test_bus_time.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_ads1015.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_adc_bank.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_pca9685.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_motor_bank.cpp
  ${TILDE_ROOT}/firmware/test/sil/test_actuator_plant.cpp
)

// The virtual DeltaHand board: the real firmware core (deltahand::App with the real
// drivers) on a simulated Feather M0. One SimClock; a SimI2cBus with the three ADS1015
// and three PCA9685 (+ TB6612) models at the board_map addresses; twelve actuator
// plants between them (motor drive from the PCA models, wiper volts into the ADS
// models, both through board_map's maps); the configuration storage in a file; the
// USB host link and the Serial1 twin UART with its wire time. The motor driver is
// wrapped by the MotorChecker.
//
// Time: the bus charges each transaction's bus time to the clock, the board charges
// CPU time for each main-loop pass, each received byte and each control step, and a
// pass that found nothing to do idles for a short quantum (BoardOptions).
//
// Plants are advanced lazily and exactly: before and after every bus transaction
// (with the drives the PCA models held before it), when an ADS1015 samples its input
// (to the sampling time), and at the end of every pass.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <memory>
#include <string>
#include <vector>

#include "deltahand/deltahand_app.hpp"
#include "drivers/adc_bank.hpp"
#include "drivers/motor_bank.hpp"
#include "file_storage.hpp"
#include "hal/i2c_bus.hpp"
#include "models/actuator_plant.hpp"
#include "models/ads1015_model.hpp"
#include "models/pca9685_model.hpp"
#include "models/sim_clock.hpp"
#include "models/sim_i2c_bus.hpp"
#include "motor_checker.hpp"
#include "trace.hpp"
#include "uart_wire.hpp"

namespace tilde {
namespace sim {

struct BoardOptions {
  ActuatorParams plant;         // every actuator's parameters (see actuator_plant.hpp)
  uint64_t seed = 1;            // plant noise (joint j gets its own stream) and the board uid
  std::string storage_path;     // configuration file; empty: RAM only (not persistent)
  uint64_t step_cpu_ns = 70000;  // per control step: ~3000 instructions at 48 MHz with flash wait states
  uint64_t loop_cpu_ns = 2000;   // per main-loop pass: port checks, poll() bookkeeping, drains
  uint64_t byte_cpu_ns = 500;    // per received byte: Serial read, COBS, CRC, dispatch
  uint64_t idle_ns = 10000;      // a pass that did nothing: the loop comes round again after this
  uint32_t i2c_gap_ns = 0;       // master time per transaction (BusTiming::gap_ns)
  size_t serial1_buffer = 350;   // Serial1 receive and transmit buffers (SAMD core SERIAL_BUFFER_SIZE)
  size_t read_chunk = 128;       // bytes the loop reads per port per pass (main.cpp's buffer)
  bool trace_host = false;       // trace rx0/tx0 bytes too
};

class Board final : public deltahand::Observer {
 public:
  static constexpr uint8_t kJoints = deltahand::kJoints;

  Board(const BoardOptions& options, Trace& trace);
  ~Board();
  Board(const Board&) = delete;
  Board& operator=(const Board&) = delete;

  // Power on (first boot, and `reset`): the chips to their power-on state, the
  // firmware's RAM anew, MotorBank::begin() then App::begin(). Storage, plants,
  // bus faults, the host bytes not yet read and the time are kept.
  void power_on();

  // Main-loop passes until the clock is at or past t_ns (a pass is not cut short:
  // a transaction or a control step may end past t_ns; an idle pass stops at it).
  void run_until(uint64_t t_ns);

  uint64_t now_ns() const { return clock_.now_ns(); }

  // Host link (USB CDC): bytes taken from the host port now, read by the firmware in
  // the next passes (read_chunk per pass).
  void host_input(const uint8_t* data, size_t n);
  size_t host_input_pending() const { return host_in_.size() - host_in_pos_; }
  // Twin link (Serial1): bytes taken from the twin port now go on the wire.
  void twin_input(const uint8_t* data, size_t n);
  size_t twin_wire_queued() const { return twin_rx_wire_.queued(); }
  // What the firmware sent (host: as it was queued; twin: as each stop bit passed).
  // The caller takes the bytes and clears the vectors.
  std::vector<uint8_t>& host_output() { return host_out_; }
  std::vector<uint8_t>& twin_output() { return twin_out_; }

  ActuatorPlant& plant(uint8_t j) { return plants_[j]; }
  const ActuatorPlant& plant(uint8_t j) const { return plants_[j]; }
  // Joint j's motor drive as the TB6612 model sees it (-1..1).
  double drive(uint8_t j) const;
  // An ADS1015 (chip index 0..2) or motor wing (board 0..2) stops / starts answering.
  void set_adc_present(uint8_t chip, bool present);
  void set_motor_present(uint8_t board, bool present);
  bool adc_present(uint8_t chip) const { return adc_present_[chip]; }
  bool motor_present(uint8_t board) const { return motor_present_[board]; }
  // A motor wing's supply (board 0..2): off, it NACKs everything and its bridges are
  // dead; on again, its PCA9685 is in the power-on reset state. Kept across power_on().
  void set_motor_power(uint8_t board, bool on);
  bool motor_power(uint8_t board) const { return pca_[board].powered(); }
  const Pca9685Model& motor_wing(uint8_t board) const { return pca_[board]; }
  // The firmware's motor driver (for tests).
  const drivers::MotorBank& motors() const;

  const deltahand::App& app() const;
  const MotorChecker& checker() const { return checker_; }
  const SimI2cBus& bus() const { return bus_; }
  const FileStorage& storage() const { return storage_; }
  FileStorage& storage() { return storage_; }
  uint64_t adc_conversions() const;

  struct Counters {
    uint64_t host_rx = 0;  // bytes the firmware read from USB
    uint64_t host_tx = 0;  // bytes it wrote to USB
    uint64_t twin_rx = 0;  // bytes that reached Serial1's receive buffer
    uint64_t twin_tx = 0;  // bytes whose stop bit left Serial1
    uint64_t twin_rx_lost = 0;  // arrived while Serial1's receive buffer was full
    uint64_t passes = 0;
    uint64_t idle_passes = 0;
    uint64_t control_steps = 0;  // all boots together
    uint64_t targets = 0;        // SET_TARGETS accepted (Observer)
    uint64_t boots = 0;
    uint64_t i2c_errors = 0;  // transactions that did not end OK (NACKs)
  };
  const Counters& counters() const { return n_; }

  // deltahand::Observer
  void on_targets(proto::Port port, uint16_t seq, uint32_t now_us) override;
  void on_control_step(uint32_t cycle_us, uint32_t now_us) override;

 private:
  // The bus as the firmware sees it: the SimI2cBus, with the plants brought up to
  // time around each transaction.
  class PlantBus final : public hal::I2cBus {
   public:
    explicit PlantBus(Board& b) : b_(b) {}
    hal::I2cStatus write(uint8_t addr, const uint8_t* data, size_t n) override;
    hal::I2cStatus write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) override;

   private:
    Board& b_;
  };

  // The firmware's RAM: everything a power cycle builds anew.
  struct Firmware {
    Firmware(Board& b, const deltahand::BoardInfo& info);
    drivers::AdcBank adc;
    drivers::MotorBank motors;
    deltahand::HostQueue host_tx;
    deltahand::TwinQueue twin_tx;
    deltahand::App app;
  };

  bool pass(uint64_t limit_ns);
  void advance_plants(uint64_t t_ns);
  void sample_drives();
  double wiper(uint8_t chip, uint8_t input, uint64_t t_ns);
  Ads1015Model::Source source(uint8_t chip);
  void drain_outputs();
  static uint64_t clock_now(void* ctx);

  BoardOptions o_;
  Trace& trace_;
  SimClock clock_;
  SimI2cBus bus_;
  PlantBus plant_bus_;
  FileStorage storage_;
  deltahand::BoardInfo info_{};
  // Plain arrays (the bus keeps pointers to them; the models have no virtual destructor).
  Ads1015Model ads_[drivers::kAdcChips];
  Pca9685Model pca_[drivers::kMotorBoards];
  std::vector<ActuatorPlant> plants_;
  double drive_[kJoints] = {};  // as the PCA models held them after the last transaction
  uint64_t plants_at_ns_ = 0;   // every plant's state is at or past this time
  int8_t adc_joint_[drivers::kAdcChips][4] = {};
  bool adc_present_[drivers::kAdcChips] = {true, true, true};
  bool motor_present_[drivers::kMotorBoards] = {true, true, true};
  MotorChecker checker_;
  std::unique_ptr<Firmware> fw_;

  std::vector<uint8_t> host_in_;  // host bytes from host_in_pos_ on are not read yet
  size_t host_in_pos_ = 0;
  UartWire twin_rx_wire_;
  std::vector<uint8_t> serial1_rx_;  // Serial1's receive buffer
  UartWire twin_tx_wire_;
  std::vector<uint8_t> host_out_;
  std::vector<uint8_t> twin_out_;
  Counters n_;
};

}  // namespace sim
}  // namespace tilde

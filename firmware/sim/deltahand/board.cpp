#include "board.hpp"

#include <cmath>

#include "deltahand_feather/board_map.hpp"

namespace tilde {
namespace sim {

static_assert(drivers::kAdcChips == 3, "Board's constructor builds three ADS1015 models");

namespace {

uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31U);
}

}  // namespace

// ---- the bus, with the plants kept up to time -------------------------------------

hal::I2cStatus Board::PlantBus::write(uint8_t addr, const uint8_t* data, size_t n) {
  b_.advance_plants(b_.clock_.now_ns());
  const hal::I2cStatus st = b_.bus_.write(addr, data, n);
  if (st != hal::I2cStatus::OK) {
    ++b_.n_.i2c_errors;
  }
  b_.advance_plants(b_.clock_.now_ns());  // with the drives from before the transaction
  b_.sample_drives();
  return st;
}

hal::I2cStatus Board::PlantBus::write_read(uint8_t addr, const uint8_t* w, size_t wn, uint8_t* r, size_t rn) {
  b_.advance_plants(b_.clock_.now_ns());
  const hal::I2cStatus st = b_.bus_.write_read(addr, w, wn, r, rn);
  if (st != hal::I2cStatus::OK) {
    ++b_.n_.i2c_errors;
  }
  b_.advance_plants(b_.clock_.now_ns());
  b_.sample_drives();
  return st;
}

// ---- construction and power -------------------------------------------------------

Board::Firmware::Firmware(Board& b, const deltahand::BoardInfo& info)
    : adc(b.plant_bus_, board::kAdcAddr, board::kAdcMap),
      motors(b.plant_bus_, board::kMotorAddr, board::kMotorMap),
      host_tx(),
      twin_tx(),
      app(b.storage_, adc, b.checker_, host_tx, twin_tx, info) {}

Board::Board(const BoardOptions& options, Trace& trace)
    : o_(options),
      trace_(trace),
      clock_(),
      bus_(clock_),
      plant_bus_(*this),
      storage_(options.storage_path),
      ads_{Ads1015Model(source(0)), Ads1015Model(source(1)), Ads1015Model(source(2))},
      pca_(),
      checker_(&Board::clock_now, this),
      twin_rx_wire_(static_cast<uint32_t>(proto::kTwinBaud)),
      twin_tx_wire_(static_cast<uint32_t>(proto::kTwinBaud)) {
  drivers::BusTiming t = bus_.timing();
  t.gap_ns = o_.i2c_gap_ns;
  bus_.set_timing(t);

  for (auto& row : adc_joint_) {
    for (int8_t& j : row) {
      j = -1;
    }
  }
  for (uint8_t j = 0; j < kJoints; ++j) {
    const drivers::AdcChannel& c = board::kAdcMap[j];
    adc_joint_[c.chip][c.input] = static_cast<int8_t>(j);
  }
  plants_.reserve(kJoints);
  for (uint8_t j = 0; j < kJoints; ++j) {
    plants_.emplace_back(o_.plant, mix64(o_.seed * 0x100000001B3ULL + j));
  }
  for (uint8_t c = 0; c < drivers::kAdcChips; ++c) {
    bus_.attach(board::kAdcAddr[c], &ads_[c]);
  }
  for (uint8_t b = 0; b < drivers::kMotorBoards; ++b) {
    bus_.attach(board::kMotorAddr[b], &pca_[b]);
  }

  info_.kind = proto::BoardKind::VIRTUAL_DELTAHAND;
  info_.persistent = !o_.storage_path.empty();
  info_.is_virtual = true;
  // A uid of its own per seed ("VDH" and 13 bytes of it), stable across runs.
  uint64_t s = o_.seed;
  info_.uid[0] = 'V';
  info_.uid[1] = 'D';
  info_.uid[2] = 'H';
  for (size_t i = 3; i < sizeof info_.uid; ++i) {
    if ((i - 3U) % 8U == 0U) {
      s = mix64(s);
    }
    info_.uid[i] = static_cast<uint8_t>(s >> (8U * ((i - 3U) % 8U)));
  }
}

Board::~Board() = default;

Ads1015Model::Source Board::source(uint8_t chip) {
  return [this, chip](uint8_t input, uint64_t t_ns) { return wiper(chip, input, t_ns); };
}

uint64_t Board::clock_now(void* ctx) { return static_cast<Board*>(ctx)->clock_.now_ns(); }

void Board::power_on() {
  advance_plants(clock_.now_ns());
  // The chips power up in their reset state (bus faults are wiring: they stay).
  for (uint8_t c = 0; c < drivers::kAdcChips; ++c) {
    ads_[c] = Ads1015Model(source(c));
  }
  for (Pca9685Model& p : pca_) {
    const bool on = p.powered();  // the wings' supply is not the MCU's
    p = Pca9685Model();
    p.set_powered(on);
  }
  sample_drives();
  // The MCU's RAM: the firmware objects, the Serial1 buffers.
  serial1_rx_.clear();
  twin_tx_wire_.clear();
  checker_.attach(nullptr, nullptr);
  fw_.reset();
  fw_.reset(new Firmware(*this, info_));
  checker_.attach(&fw_->motors, &fw_->app.config());
  fw_->app.set_observer(this);
  // As the Feather's setup(): bus clock, motors coasting, then the app.
  drivers::BusTiming t = bus_.timing();
  t.clock_hz = 400000U;
  bus_.set_timing(t);
  fw_->motors.begin(board::kPwmHz);
  fw_->app.begin(clock_.now_us());
  ++n_.boots;
}

const deltahand::App& Board::app() const { return fw_->app; }

// ---- plants and chips --------------------------------------------------------------

void Board::advance_plants(uint64_t t_ns) {
  if (t_ns <= plants_at_ns_) {
    return;  // every plant is there already (their state is on a 50 us grid)
  }
  uint64_t at = UINT64_MAX;
  for (uint8_t j = 0; j < kJoints; ++j) {
    plants_[j].advance_to(t_ns, drive_[j]);
    at = plants_[j].time_ns() < at ? plants_[j].time_ns() : at;
  }
  plants_at_ns_ = at;
}

void Board::sample_drives() {
  for (uint8_t j = 0; j < kJoints; ++j) {
    const drivers::MotorPort& mp = board::kMotorMap[j];
    drive_[j] = pca_[mp.board].motor_drive(mp.port);
  }
}

double Board::drive(uint8_t j) const {
  const drivers::MotorPort& mp = board::kMotorMap[j];
  return pca_[mp.board].motor_drive(mp.port);
}

double Board::wiper(uint8_t chip, uint8_t input, uint64_t t_ns) {
  const int8_t j = input < 4U ? adc_joint_[chip][input] : -1;
  if (j < 0) {
    return 0.0;  // an unwired input: tied to ground
  }
  ActuatorPlant& p = plants_[static_cast<uint8_t>(j)];
  p.advance_to(t_ns, drive_[static_cast<uint8_t>(j)]);
  return p.wiper_volts();
}

void Board::set_adc_present(uint8_t chip, bool present) {
  adc_present_[chip] = present;
  bus_.set_present(board::kAdcAddr[chip], present);
}

void Board::set_motor_present(uint8_t board_index, bool present) {
  motor_present_[board_index] = present;
  bus_.set_present(board::kMotorAddr[board_index], present);
}

void Board::set_motor_power(uint8_t board_index, bool on) {
  advance_plants(clock_.now_ns());  // with the drives from before the change
  pca_[board_index].set_powered(on);
  sample_drives();
}

const drivers::MotorBank& Board::motors() const { return fw_->motors; }

uint64_t Board::adc_conversions() const {
  uint64_t n = 0;
  for (const Ads1015Model& a : ads_) {
    n += a.conversions();
  }
  return n;
}

// ---- serial links ------------------------------------------------------------------

void Board::host_input(const uint8_t* data, size_t n) {
  // Read bytes are dropped from the front only once they are half the buffer: an
  // erase per 128-byte pass would move up to 128 KiB each time (issue 21).
  if (host_in_pos_ > 0U && host_in_pos_ * 2U >= host_in_.size()) {
    host_in_.erase(host_in_.begin(), host_in_.begin() + static_cast<std::ptrdiff_t>(host_in_pos_));
    host_in_pos_ = 0;
  }
  host_in_.insert(host_in_.end(), data, data + n);
}

void Board::twin_input(const uint8_t* data, size_t n) { twin_rx_wire_.send(data, n, clock_.now_ns()); }

void Board::drain_outputs() {
  deltahand::HostQueue& hq = fw_->host_tx;
  const uint8_t* p = nullptr;
  for (size_t n = hq.peek(p); n > 0U; n = hq.peek(p)) {
    if (o_.trace_host) {
      for (size_t i = 0; i < n; ++i) {
        trace_.byte(clock_.now_ns(), "tx0", p[i]);
      }
    }
    host_out_.insert(host_out_.end(), p, p + n);
    n_.host_tx += n;
    hq.consume(n);
  }
  // Serial1.write(): as much as its transmit buffer takes; then one frame per byte.
  deltahand::TwinQueue& tq = fw_->twin_tx;
  for (size_t n = tq.peek(p); n > 0U; n = tq.peek(p)) {
    const size_t room = o_.serial1_buffer > twin_tx_wire_.queued() ? o_.serial1_buffer - twin_tx_wire_.queued() : 0U;
    if (room == 0U) {
      break;
    }
    const size_t k = n < room ? n : room;
    twin_tx_wire_.send(p, k, clock_.now_ns());
    tq.consume(k);
  }
  twin_tx_wire_.deliver(clock_.now_ns(), [this](const UartWire::Byte& b) {
    trace_.byte(b.stop_ns, "tx1", b.value);
    twin_out_.push_back(b.value);
    ++n_.twin_tx;
  });
}

// ---- the main loop -----------------------------------------------------------------

bool Board::pass(uint64_t limit_ns) {
  deltahand::App& app = fw_->app;
  ++n_.passes;
  // Serial1's receive interrupt has put every byte whose stop bit passed in its buffer.
  twin_rx_wire_.deliver(clock_.now_ns(), [this](const UartWire::Byte& b) {
    trace_.byte(b.stop_ns, "rx1", b.value);
    if (serial1_rx_.size() < o_.serial1_buffer) {
      serial1_rx_.push_back(b.value);
    } else {
      ++n_.twin_rx_lost;
    }
  });

  // As the Feather's loop(): bus clock, read both ports, poll, drain.
  if (app.take_bus_change()) {
    drivers::BusTiming t = bus_.timing();
    t.clock_hz = static_cast<uint32_t>(app.config().i2c_khz) * 1000U;
    bus_.set_timing(t);
  }
  bool did = false;
  const uint32_t now = clock_.now_us();
  size_t read = 0;
  if (host_input_pending() > 0U) {
    const size_t left = host_input_pending();
    const size_t n = left < o_.read_chunk ? left : o_.read_chunk;
    const uint8_t* p = host_in_.data() + host_in_pos_;
    if (o_.trace_host) {
      for (size_t i = 0; i < n; ++i) {
        trace_.byte(clock_.now_ns(), "rx0", p[i]);
      }
    }
    fw_->app.on_host_bytes(p, n, now);
    host_in_pos_ += n;
    if (host_in_pos_ == host_in_.size()) {
      host_in_.clear();
      host_in_pos_ = 0;
    }
    n_.host_rx += n;
    read += n;
  }
  if (!serial1_rx_.empty()) {
    const size_t n = serial1_rx_.size() < o_.read_chunk ? serial1_rx_.size() : o_.read_chunk;
    fw_->app.on_twin_bytes(serial1_rx_.data(), n, now);
    serial1_rx_.erase(serial1_rx_.begin(), serial1_rx_.begin() + static_cast<std::ptrdiff_t>(n));
    n_.twin_rx += n;
    read += n;
  }
  if (read > 0U) {
    clock_.advance(read * o_.byte_cpu_ns);
    app.set_rx_lost(proto::Port::TWIN, static_cast<uint32_t>(n_.twin_rx_lost));
    did = true;
  }
  const uint32_t steps = app.control_steps();
  did = app.poll(clock_.now_us()) || did;
  if (app.control_steps() != steps) {
    clock_.advance(o_.step_cpu_ns);
  }
  clock_.advance(o_.loop_cpu_ns);
  drain_outputs();
  if (!did) {
    ++n_.idle_passes;
    const uint64_t t = clock_.now_ns();
    if (limit_ns > t) {
      clock_.advance(limit_ns - t < o_.idle_ns ? limit_ns - t : o_.idle_ns);
    }
  }
  advance_plants(clock_.now_ns());
  return did;
}

void Board::run_until(uint64_t t_ns) {
  while (clock_.now_ns() < t_ns) {
    pass(t_ns);
  }
}

// ---- observer ----------------------------------------------------------------------

void Board::on_targets(proto::Port port, uint16_t seq, uint32_t now_us) {
  (void)now_us;
  ++n_.targets;
  trace_.line(clock_.now_ns(), "targets %s %u", port == proto::Port::HOST ? "host" : "twin",
              static_cast<unsigned>(seq));
}

void Board::on_control_step(uint32_t cycle_us, uint32_t now_us) {
  (void)now_us;
  ++n_.control_steps;
  trace_.line(clock_.now_ns(), "step %u", static_cast<unsigned>(cycle_us));
}

}  // namespace sim
}  // namespace tilde

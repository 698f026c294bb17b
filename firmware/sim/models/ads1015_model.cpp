#include "models/ads1015_model.hpp"

#include <cmath>
#include <utility>

// Registers: pointer 0 conversion (read-only), 1 config, 2 Lo_thresh, 3 Hi_thresh.
// A 1-byte write sets the pointer; a 3-byte write (pointer + MSB + LSB) writes the
// register (a 2-byte write sets the pointer only; bytes beyond the third are ignored).
// Reads return the pointed register MSB first, repeating for more than 2 bytes.
//
// Conversion: the input is sampled when it starts, converted with the PGA's LSB
// (full scale / 2048: 2 mV at FS_4096) to the nearest count, clipped to -2048..2047
// and left-justified (counts << 4). Single-shot: starts on a config write with OS = 1
// and MODE = 1, unless one is already running; it lasts period * rate_factor + 25 us,
// during which OS reads 0. Continuous (MODE = 0): starts on every config write with
// MODE = 0; conversion k samples at t_write + 25 us + k * P and ends at + (k + 1) * P,
// P = period * rate_factor; OS reads 0 (always converting).

namespace tilde {
namespace sim {
namespace {

constexpr uint16_t kOs = 0x8000;
constexpr uint16_t kModeSingle = 0x0100;
constexpr uint64_t kWakeNs = 25000;

uint32_t sps(uint16_t config) {
  static const uint32_t kSps[8] = {128, 250, 490, 920, 1600, 2400, 3300, 3300};
  return kSps[(config >> 5) & 0x07U];
}

double full_scale(uint16_t config) {
  static const double kFs[8] = {6.144, 4.096, 2.048, 1.024, 0.512, 0.256, 0.256, 0.256};
  return kFs[(config >> 9) & 0x07U];
}

}  // namespace

Ads1015Model::Ads1015Model(Source source) : source_(std::move(source)) {}

uint64_t Ads1015Model::period_ns() const {
  return static_cast<uint64_t>(std::llround(1e9 / static_cast<double>(sps(config_)) * rate_factor_));
}

uint64_t Ads1015Model::conversion_ns() const { return period_ns() + kWakeNs; }

int16_t Ads1015Model::convert(uint8_t mux, uint64_t t_ns) const {
  double v = 0.0;
  auto in = [&](uint8_t i) { return source_ ? source_(i, t_ns) : 0.0; };
  switch (mux & 0x07U) {
    case 0: v = in(0) - in(1); break;
    case 1: v = in(0) - in(3); break;
    case 2: v = in(1) - in(3); break;
    case 3: v = in(2) - in(3); break;
    default: v = in(static_cast<uint8_t>(mux - 4U)); break;
  }
  const double lsb = full_scale(config_) / 2048.0;
  long c = std::lround(v / lsb);
  if (c > 2047) {
    c = 2047;
  } else if (c < -2048) {
    c = -2048;
  }
  return static_cast<int16_t>(c);
}

void Ads1015Model::settle(uint64_t t_ns) {
  if (busy_ && t_ns >= done_at_ns_) {
    conversion_ = static_cast<uint16_t>(static_cast<uint16_t>(pending_) << 4);
    busy_ = false;
    ++conversions_;
  }
  if (continuous_) {
    const uint64_t p = period_ns();
    const uint64_t first = cont_start_ns_ + kWakeNs;
    if (p > 0 && t_ns >= first + p) {
      const uint64_t done = (t_ns - first) / p;  // conversions ended by t_ns
      if (done > cont_done_) {
        const uint8_t mux = static_cast<uint8_t>((config_ >> 12) & 0x07U);
        const int16_t c = convert(mux, first + (done - 1U) * p);
        conversion_ = static_cast<uint16_t>(static_cast<uint16_t>(c) << 4);
        conversions_ += done - cont_done_;
        cont_done_ = done;
      }
    }
  }
}

uint16_t Ads1015Model::config(uint64_t t_ns) {
  settle(t_ns);
  const bool idle = !continuous_ && !busy_;
  return static_cast<uint16_t>((config_ & 0x7FFFU) | (idle ? kOs : 0U));
}

uint16_t Ads1015Model::conversion(uint64_t t_ns) {
  settle(t_ns);
  return conversion_;
}

bool Ads1015Model::on_write(const uint8_t* data, size_t n, uint64_t t_ns) {
  settle(t_ns);
  if (n == 0) {
    return true;
  }
  pointer_ = static_cast<uint8_t>(data[0] & 0x03U);
  if (n < 3) {
    return true;
  }
  const uint16_t v = static_cast<uint16_t>((data[1] << 8) | data[2]);
  switch (pointer_) {
    case 1: {
      // OS is not stored (it reads back the converter's state).
      config_ = static_cast<uint16_t>(v & 0x7FFFU);
      if ((v & kModeSingle) != 0U) {
        continuous_ = false;
        if ((v & kOs) != 0U && !busy_) {
          const uint8_t mux = static_cast<uint8_t>((v >> 12) & 0x07U);
          pending_ = convert(mux, t_ns);
          busy_ = true;
          done_at_ns_ = t_ns + conversion_ns();
        }
      } else {
        continuous_ = true;
        cont_start_ns_ = t_ns;
        cont_done_ = 0;
      }
      break;
    }
    case 2:
      lo_thresh_ = v;
      break;
    case 3:
      hi_thresh_ = v;
      break;
    default:
      break;  // the conversion register is read-only
  }
  return true;
}

void Ads1015Model::on_read(uint8_t* data, size_t n, uint64_t t_ns) {
  settle(t_ns);
  uint16_t v = 0;
  switch (pointer_) {
    case 0:
      v = conversion_;
      if (busy_) {
        ++stale_reads_;
      }
      break;
    case 1:
      v = config(t_ns);
      break;
    case 2:
      v = lo_thresh_;
      break;
    default:
      v = hi_thresh_;
      break;
  }
  for (size_t i = 0; i < n; ++i) {
    data[i] = (i & 1U) == 0U ? static_cast<uint8_t>(v >> 8) : static_cast<uint8_t>(v & 0xFFU);
  }
}

}  // namespace sim
}  // namespace tilde

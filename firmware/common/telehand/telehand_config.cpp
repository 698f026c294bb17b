#include "telehand/telehand_config.hpp"

#include "protocol/param_check.hpp"
#include "protocol/wire.hpp"
#include "storage/record.hpp"

namespace tilde {
namespace telehand {

using proto::Error;
namespace param = proto::param;

void config_defaults(Config& c) {
  for (uint8_t i = 0; i < kSliders; ++i) {
    c.raw_min[i] = static_cast<uint16_t>(proto::param_default(param::kCalRawMin, i));
    c.raw_max[i] = static_cast<uint16_t>(proto::param_default(param::kCalRawMax, i));
    c.invert[i] = static_cast<uint8_t>(proto::param_default(param::kCalInvert, i));
    c.joint_map[i] = static_cast<uint8_t>(proto::param_default(param::kCalJointMap, i));
    c.pin[i] = static_cast<uint8_t>(proto::param_default(param::kSliderPin, i));
  }
  c.filter_cutoff_hz = static_cast<uint16_t>(proto::param_default(param::kFilterCutoffHz, 0));
  c.deadband_counts = static_cast<uint8_t>(proto::param_default(param::kDeadbandCounts, 0));
  c.scan_hz = static_cast<uint16_t>(proto::param_default(param::kScanHz, 0));
  c.oversample = static_cast<uint8_t>(proto::param_default(param::kOversample, 0));
  c.adc_clock_khz = static_cast<uint16_t>(proto::param_default(param::kAdcClockKhz, 0));
  c.sliders_hz = static_cast<uint16_t>(proto::param_default(param::kSlidersHz, 0));
  c.sliders_twin_hz = static_cast<uint16_t>(proto::param_default(param::kSlidersTwinHz, 0));
  c.twin_hz = static_cast<uint16_t>(proto::param_default(param::kTwinHz, 0));
  c.twin_enable = static_cast<uint8_t>(proto::param_default(param::kTwinEnable, 0));
  c.host_baud = static_cast<uint32_t>(proto::param_default(param::kHostBaud, 0));
}

bool joint_map_valid(const Config& c) {
  uint16_t seen = 0;
  for (size_t i = 0; i < kSliders; ++i) {
    if (c.joint_map[i] >= kSliders) {
      return false;
    }
    seen = static_cast<uint16_t>(seen | (1U << c.joint_map[i]));
  }
  return seen == 0x0FFFU;
}

Error config_get(const Config& c, uint16_t id, uint8_t index, int32_t& value) {
  const Error e = proto::param_check_read(id, index, proto::kBoardTeleHand);
  if (e != Error::NONE) {
    return e;
  }
  switch (id) {
    case param::kCalRawMin: value = c.raw_min[index]; break;
    case param::kCalRawMax: value = c.raw_max[index]; break;
    case param::kCalInvert: value = c.invert[index]; break;
    case param::kCalJointMap: value = c.joint_map[index]; break;
    case param::kSliderPin: value = c.pin[index]; break;
    case param::kFilterCutoffHz: value = c.filter_cutoff_hz; break;
    case param::kDeadbandCounts: value = c.deadband_counts; break;
    case param::kScanHz: value = c.scan_hz; break;
    case param::kOversample: value = c.oversample; break;
    case param::kAdcClockKhz: value = c.adc_clock_khz; break;
    case param::kSlidersHz: value = c.sliders_hz; break;
    case param::kSlidersTwinHz: value = c.sliders_twin_hz; break;
    case param::kTwinHz: value = c.twin_hz; break;
    case param::kTwinEnable: value = c.twin_enable; break;
    case param::kHostBaud: value = static_cast<int32_t>(c.host_baud); break;
    default: return Error::UNKNOWN_PARAM;
  }
  return Error::NONE;
}

uint8_t adc_prescaler_bits(uint16_t clock_khz) {
  switch (clock_khz) {
    case 125: return 7;  // /128
    case 250: return 6;  // /64
    case 500: return 5;  // /32
    case 1000: return 4; // /16
    default: return 0;
  }
}

namespace {

bool adc_budget_ok(uint16_t scan_hz, uint8_t oversample, uint16_t clock_khz) {
  // Conversion clocks per second against the ADC clock, within the load limit.
  const uint32_t clocks = static_cast<uint32_t>(kSliders) * oversample * kConversionClocks * scan_hz;
  return clocks <= static_cast<uint32_t>(clock_khz) * kMaxAdcLoadPermille;
}

}  // namespace

Error config_set(Config& c, uint16_t id, uint8_t index, int32_t value, uint16_t& detail) {
  const Error e = proto::param_check_write(id, index, value, proto::kBoardTeleHand, detail);
  if (e != Error::NONE) {
    return e;
  }
  const uint16_t v16 = static_cast<uint16_t>(value);
  const uint8_t v8 = static_cast<uint8_t>(value);
  switch (id) {
    case param::kCalRawMin: c.raw_min[index] = v16; break;
    case param::kCalRawMax: c.raw_max[index] = v16; break;
    case param::kCalInvert: c.invert[index] = v8; break;
    case param::kCalJointMap: c.joint_map[index] = v8; break;
    case param::kSliderPin: c.pin[index] = v8; break;
    case param::kFilterCutoffHz:
      // The cutoff must stay below Nyquist of the scan rate.
      if (2U * v16 >= c.scan_hz) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.filter_cutoff_hz = v16;
      break;
    case param::kDeadbandCounts: c.deadband_counts = v8; break;
    case param::kScanHz:
      if (!adc_budget_ok(v16, c.oversample, c.adc_clock_khz)) {
        detail = param::kOversample;
        return Error::OUT_OF_RANGE;
      }
      if (v16 < c.sliders_hz || v16 < c.sliders_twin_hz || v16 < c.twin_hz || 2U * c.filter_cutoff_hz >= v16) {
        detail = v16 < c.sliders_hz        ? param::kSlidersHz
                 : v16 < c.sliders_twin_hz ? param::kSlidersTwinHz
                 : v16 < c.twin_hz         ? param::kTwinHz
                                           : param::kFilterCutoffHz;
        return Error::OUT_OF_RANGE;
      }
      c.scan_hz = v16;
      break;
    case param::kOversample:
      if (!adc_budget_ok(c.scan_hz, v8, c.adc_clock_khz)) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.oversample = v8;
      break;
    case param::kSlidersHz:
      if (v16 > c.scan_hz) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.sliders_hz = v16;
      break;
    case param::kSlidersTwinHz:
      if (v16 > c.scan_hz) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.sliders_twin_hz = v16;
      break;
    case param::kTwinHz:
      if (v16 > c.scan_hz) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.twin_hz = v16;
      break;
    case param::kTwinEnable: c.twin_enable = v8; break;
    case param::kAdcClockKhz:
      if (adc_prescaler_bits(v16) == 0U) {
        return Error::BAD_VALUE;
      }
      if (!adc_budget_ok(c.scan_hz, c.oversample, v16)) {
        detail = param::kScanHz;
        return Error::OUT_OF_RANGE;
      }
      c.adc_clock_khz = v16;
      break;
    case param::kHostBaud: c.host_baud = static_cast<uint32_t>(value); break;
    default: return Error::UNKNOWN_PARAM;
  }
  return Error::NONE;
}

namespace {

void pack_config(const Config& c, uint8_t* p) {
  for (size_t i = 0; i < kSliders; ++i) {
    p = proto::put_u16(p, c.raw_min[i]);
    p = proto::put_u16(p, c.raw_max[i]);
    *p++ = c.invert[i];
    *p++ = c.joint_map[i];
    *p++ = c.pin[i];
  }
  p = proto::put_u16(p, c.filter_cutoff_hz);
  *p++ = c.deadband_counts;
  p = proto::put_u16(p, c.scan_hz);
  *p++ = c.oversample;
  p = proto::put_u16(p, c.sliders_hz);
  p = proto::put_u16(p, c.sliders_twin_hz);
  p = proto::put_u16(p, c.twin_hz);
  *p++ = c.twin_enable;
  p = proto::put_u32(p, c.host_baud);
  proto::put_u16(p, c.adc_clock_khz);
}

// Every field is range-checked again on load: a record with a valid CRC but values
// this firmware would reject (another build's limits) falls back to defaults.
bool unpack_config(const uint8_t* p, Config& out) {
  Config c;
  config_defaults(c);
  uint16_t detail = 0;
  const uint8_t* q = p;
  for (uint8_t i = 0; i < kSliders; ++i) {
    if (config_set(c, param::kCalRawMin, i, proto::get_u16(q), detail) != Error::NONE ||
        config_set(c, param::kCalRawMax, i, proto::get_u16(q + 2), detail) != Error::NONE ||
        config_set(c, param::kCalInvert, i, q[4], detail) != Error::NONE ||
        config_set(c, param::kCalJointMap, i, q[5], detail) != Error::NONE ||
        config_set(c, param::kSliderPin, i, q[6], detail) != Error::NONE) {
      return false;
    }
    q += 7;
  }
  const uint16_t cutoff = proto::get_u16(q);
  const uint8_t deadband = q[2];
  const uint16_t scan = proto::get_u16(q + 3);
  const uint8_t oversample = q[5];
  const uint16_t sliders = proto::get_u16(q + 6);
  const uint16_t sliders_twin = proto::get_u16(q + 8);
  const uint16_t twin = proto::get_u16(q + 10);
  const uint8_t twin_enable = q[12];
  const uint32_t host_baud = proto::get_u32(q + 13);
  const uint16_t adc_clock = proto::get_u16(q + 17);
  // Rates first lowered to their minimum so the cross-checks pass in any order.
  c.sliders_hz = 0;
  c.sliders_twin_hz = 0;
  c.twin_hz = 10;
  c.filter_cutoff_hz = 0;
  c.oversample = 1;
  c.adc_clock_khz = 1000;
  if (config_set(c, param::kScanHz, 0, scan, detail) != Error::NONE ||
      config_set(c, param::kOversample, 0, oversample, detail) != Error::NONE ||
      config_set(c, param::kAdcClockKhz, 0, adc_clock, detail) != Error::NONE ||
      config_set(c, param::kSlidersHz, 0, sliders, detail) != Error::NONE ||
      config_set(c, param::kSlidersTwinHz, 0, sliders_twin, detail) != Error::NONE ||
      config_set(c, param::kTwinHz, 0, twin, detail) != Error::NONE ||
      config_set(c, param::kFilterCutoffHz, 0, cutoff, detail) != Error::NONE ||
      config_set(c, param::kDeadbandCounts, 0, deadband, detail) != Error::NONE ||
      config_set(c, param::kTwinEnable, 0, twin_enable, detail) != Error::NONE ||
      config_set(c, param::kHostBaud, 0, static_cast<int32_t>(host_baud), detail) != Error::NONE || !joint_map_valid(c)) {
    return false;
  }
  out = c;
  return true;
}

}  // namespace

bool config_save(Storage& s, const Config& c) {
  uint8_t buf[kConfigPayload];
  pack_config(c, buf);
  if (!record_store(s, kConfigAddr, kConfigMagic, kConfigVersion, buf, sizeof buf)) {
    return false;
  }
  // Verify by reading back.
  Config back;
  return config_load(s, back);
}

bool config_load(Storage& s, Config& c) {
  uint8_t buf[kConfigPayload];
  if (record_load(s, kConfigAddr, kConfigMagic, kConfigVersion, buf, sizeof buf) != RecordStatus::OK) {
    return false;
  }
  return unpack_config(buf, c);
}

}  // namespace telehand
}  // namespace tilde

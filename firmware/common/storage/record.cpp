#include "storage/record.hpp"

#include "protocol/crc16.hpp"
#include "protocol/wire.hpp"

namespace tilde {

RecordStatus record_load(Storage& s, uint16_t addr, uint16_t magic, uint8_t version, uint8_t* payload, size_t len) {
  uint8_t head[4];
  if (len > 255U) {
    return RecordStatus::IO_ERROR;
  }
  if (!s.read(addr, head, sizeof head)) {
    return RecordStatus::IO_ERROR;
  }
  if (proto::get_u16(head) != magic) {
    return RecordStatus::MISSING;
  }
  if (head[2] != version || head[3] != len) {
    return RecordStatus::BAD_VERSION;
  }
  uint8_t tail[2];
  if (!s.read(static_cast<uint16_t>(addr + 4U), payload, len) ||
      !s.read(static_cast<uint16_t>(addr + 4U + len), tail, sizeof tail)) {
    return RecordStatus::IO_ERROR;
  }
  uint16_t crc = proto::crc16(head, sizeof head);
  crc = proto::crc16_update(crc, payload, len);
  return crc == proto::get_u16(tail) ? RecordStatus::OK : RecordStatus::BAD_CRC;
}

bool record_store(Storage& s, uint16_t addr, uint16_t magic, uint8_t version, const uint8_t* payload, size_t len) {
  if (len > 255U) {
    return false;
  }
  uint8_t head[4];
  proto::put_u16(head, magic);
  head[2] = version;
  head[3] = static_cast<uint8_t>(len);
  uint16_t crc = proto::crc16(head, sizeof head);
  crc = proto::crc16_update(crc, payload, len);
  uint8_t tail[2];
  proto::put_u16(tail, crc);
  // Invalidate first, so a reset mid-write leaves a record that reads as bad, never a mix.
  const uint8_t blank[2] = {0xFF, 0xFF};
  return s.write(addr, blank, sizeof blank) && s.write(static_cast<uint16_t>(addr + 2U), head + 2, 2) &&
         s.write(static_cast<uint16_t>(addr + 4U), payload, len) &&
         s.write(static_cast<uint16_t>(addr + 4U + len), tail, sizeof tail) && s.write(addr, head, 2);
}

}  // namespace tilde

// Storage for the virtual DeltaHand's configuration: a RAM image of kSize bytes
// (erased: 0xFF), backed by a file. The file is read at construction (missing: erased;
// shorter: the rest erased) and rewritten, whole and atomically (a temporary file
// renamed over it), on every write(), so a crash or a kill never loses a stored
// configuration nor leaves half of one. Without a path it is RAM only.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include <string>
#include <vector>

#include "storage/storage.hpp"

namespace tilde {
namespace sim {

class FileStorage final : public Storage {
 public:
  static constexpr uint16_t kSize = 4096;

  // Throws std::runtime_error when the file exists but cannot be read.
  explicit FileStorage(std::string path);

  bool read(uint16_t addr, uint8_t* data, size_t n) override;
  bool write(uint16_t addr, const uint8_t* data, size_t n) override;
  // Every byte back to 0xFF (and the file rewritten): what bossac --erase does to the
  // Feather's flash rows on an upload.
  bool erase();

  const std::string& path() const { return path_; }
  uint64_t writes() const { return writes_; }
  uint64_t save_errors() const { return save_errors_; }
  // True if the file did not exist at start.
  bool started_blank() const { return started_blank_; }

 private:
  bool save();

  std::string path_;
  std::vector<uint8_t> image_;
  uint64_t writes_ = 0;
  uint64_t save_errors_ = 0;
  bool started_blank_ = true;
};

}  // namespace sim
}  // namespace tilde

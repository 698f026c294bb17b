#include "file_storage.hpp"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace tilde {
namespace sim {

FileStorage::FileStorage(std::string path) : path_(std::move(path)), image_(kSize, 0xFF) {
  if (path_.empty()) {
    return;
  }
  FILE* f = fopen(path_.c_str(), "rb");
  if (f == nullptr) {
    if (errno != ENOENT) {
      throw std::runtime_error("cannot read storage file '" + path_ + "': " + strerror(errno));
    }
    return;
  }
  started_blank_ = false;
  const size_t n = fread(image_.data(), 1, image_.size(), f);
  (void)n;  // a short file: the rest stays erased
  fclose(f);
}

bool FileStorage::read(uint16_t addr, uint8_t* data, size_t n) {
  if (static_cast<size_t>(addr) + n > kSize) {
    return false;
  }
  memcpy(data, image_.data() + addr, n);
  return true;
}

bool FileStorage::write(uint16_t addr, const uint8_t* data, size_t n) {
  if (static_cast<size_t>(addr) + n > kSize) {
    return false;
  }
  memcpy(image_.data() + addr, data, n);
  ++writes_;
  return save();
}

bool FileStorage::erase() {
  std::fill(image_.begin(), image_.end(), static_cast<uint8_t>(0xFF));
  ++writes_;
  return save();
}

bool FileStorage::save() {
  if (path_.empty()) {
    return true;
  }
  const std::string tmp = path_ + ".tmp" + std::to_string(static_cast<long>(getpid()));
  FILE* f = fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    ++save_errors_;
    return false;
  }
  const size_t n = fwrite(image_.data(), 1, image_.size(), f);
  if (fclose(f) != 0 || n != image_.size() || rename(tmp.c_str(), path_.c_str()) != 0) {
    unlink(tmp.c_str());
    ++save_errors_;
    return false;
  }
  return true;
}

}  // namespace sim
}  // namespace tilde

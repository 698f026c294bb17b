#include "trace.hpp"

#include <stdarg.h>

namespace tilde {
namespace sim {

namespace {

constexpr size_t kBufBytes = 1U << 20U;

char* put_u64(char* p, uint64_t v) {
  char tmp[24];
  int n = 0;
  do {
    tmp[n++] = static_cast<char>('0' + v % 10U);
    v /= 10U;
  } while (v != 0U);
  while (n > 0) {
    *p++ = tmp[--n];
  }
  return p;
}

}  // namespace

Trace::~Trace() { close(); }

bool Trace::open(const std::string& path) {
  close();
  file_ = fopen(path.c_str(), "a");
  if (file_ == nullptr) {
    return false;
  }
  buf_.assign(kBufBytes, 0);
  len_ = 0;
  return true;
}

void Trace::reserve(size_t n) {
  if (len_ + n > buf_.size()) {
    flush();
  }
}

void Trace::byte(uint64_t t_ns, const char* event, uint8_t b) {
  static const char kHex[] = "0123456789abcdef";
  if (file_ == nullptr) {
    return;
  }
  reserve(64);
  char* const start = buf_.data() + len_;
  char* p = put_u64(start, t_ns / 1000U);
  *p++ = ' ';
  for (int i = 0; event[i] != '\0' && i < 16; ++i) {
    *p++ = event[i];
  }
  *p++ = ' ';
  *p++ = kHex[b >> 4U];
  *p++ = kHex[b & 15U];
  *p++ = '\n';
  len_ += static_cast<size_t>(p - start);
}

void Trace::line(uint64_t t_ns, const char* fmt, ...) {
  if (file_ == nullptr) {
    return;
  }
  reserve(600);
  char* const start = buf_.data() + len_;
  char* p = put_u64(start, t_ns / 1000U);
  *p++ = ' ';
  va_list ap;
  va_start(ap, fmt);
  const int n = vsnprintf(p, 560, fmt, ap);
  va_end(ap);
  if (n < 0) {
    return;
  }
  p += n < 559 ? n : 559;
  *p++ = '\n';
  len_ += static_cast<size_t>(p - start);
}

void Trace::flush() {
  if (file_ != nullptr && len_ > 0U) {
    if (fwrite(buf_.data(), 1, len_, file_) != len_) {
      perror("deltahand_sim: trace write");
    }
    fflush(file_);
  }
  len_ = 0;
}

void Trace::close() {
  flush();
  if (file_ != nullptr) {
    fclose(file_);
    file_ = nullptr;
  }
}

}  // namespace sim
}  // namespace tilde

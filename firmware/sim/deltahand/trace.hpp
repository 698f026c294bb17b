// The event trace of the virtual DeltaHand: "<sim_us> <event> ..." lines appended to
// a file, buffered in memory (1 MiB) and written out on flush() (the harness flushes
// before every control reply, at the end of every run, every 0.25 s of wall time and
// on exit). Disabled (every call a no-op) without a file.
#pragma once

#include <stdint.h>
#include <stdio.h>

#include <string>
#include <vector>

namespace tilde {
namespace sim {

class Trace {
 public:
  Trace() = default;
  ~Trace();
  Trace(const Trace&) = delete;
  Trace& operator=(const Trace&) = delete;

  // Opens `path` for appending; false (errno set) on failure.
  bool open(const std::string& path);
  bool enabled() const { return file_ != nullptr; }

  // "<t_us> <event> <hh>"
  void byte(uint64_t t_ns, const char* event, uint8_t b);
  // "<t_us> <printf text>"
  void line(uint64_t t_ns, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
  void flush();
  void close();

 private:
  void reserve(size_t n);

  FILE* file_ = nullptr;
  std::vector<char> buf_;
  size_t len_ = 0;
};

}  // namespace sim
}  // namespace tilde

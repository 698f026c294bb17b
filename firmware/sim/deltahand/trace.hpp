// The event trace of the virtual DeltaHand: "<sim_us> <event> ..." lines, the C++ face
// of firmware/sim/common/sim_trace.h (buffered 1 MiB, written out on flush(); the
// harness flushes before every control reply, at the end of every run, every 0.25 s of
// wall time and on exit). Disabled (every call a no-op) without a file. Times in ns.
#pragma once

#include <stdint.h>

#include <string>

#include "common/sim_trace.h"

namespace tilde {
namespace sim {

class Trace {
 public:
  Trace() = default;
  ~Trace() { close(); }
  Trace(const Trace&) = delete;
  Trace& operator=(const Trace&) = delete;

  // Opens `path` for appending; false (errno set) on failure.
  bool open(const std::string& path) { return sim_trace_open(&t_, path.c_str()) == 0; }
  bool enabled() const { return t_.file != nullptr; }

  // "<t_us> <event> <hh>"
  void byte(uint64_t t_ns, const char* event, uint8_t b) { sim_trace_byte(&t_, t_ns / 1000U, event, b); }
  // "<t_us> <printf text>"
  void line(uint64_t t_ns, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
  void flush() { sim_trace_flush(&t_); }
  void close() { sim_trace_close(&t_); }

 private:
  sim_trace_t t_{};
};

}  // namespace sim
}  // namespace tilde

#include "trace.hpp"

#include <stdarg.h>

namespace tilde {
namespace sim {

void Trace::line(uint64_t t_ns, const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  sim_trace_vline(&t_, t_ns / 1000U, fmt, ap);
  va_end(ap);
}

}  // namespace sim
}  // namespace tilde

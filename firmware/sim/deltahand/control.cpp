#include "control.hpp"

#include <stdexcept>
#include <utility>

namespace tilde {
namespace sim {

ControlChannel::ControlChannel(const PortSpec& spec, int stdout_fd, Handler handler) : handler_(std::move(handler)) {
  sim_ctrl_init(&c_, &spec, stdout_fd, &ControlChannel::on_line, this);
}

ControlChannel::~ControlChannel() { sim_ctrl_close(&c_); }

void ControlChannel::open() {
  char err[512];
  if (sim_ctrl_open(&c_, err, sizeof err) != 0) {
    throw std::runtime_error(err);
  }
}

std::string ControlChannel::name() const {
  char buf[64];
  sim_ctrl_name(&c_, buf, sizeof buf);
  return buf;
}

int ControlChannel::on_line(void* ctx, sim_ctrl_client_t* c, char* line) {
  return static_cast<ControlChannel*>(ctx)->handler_(*c, line) ? 1 : 0;
}

}  // namespace sim
}  // namespace tilde

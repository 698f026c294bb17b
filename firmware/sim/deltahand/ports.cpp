#include "ports.hpp"

#include <stdexcept>
#include <utility>

namespace tilde {
namespace sim {

SerialPort::SerialPort(std::string label, const PortSpec& spec, bool verbose) : label_(std::move(label)) {
  sim_port_init(&p_, label_.c_str(), &spec, verbose ? 1 : 0);
}

SerialPort::~SerialPort() { sim_port_close(&p_); }

void SerialPort::open() {
  char err[512];
  if (sim_port_open(&p_, err, sizeof err) != 0) {
    throw std::runtime_error(err);
  }
}

std::string SerialPort::name() const {
  char buf[300];
  sim_port_name(&p_, buf, sizeof buf);
  return buf;
}

size_t SerialPort::take_input(std::vector<uint8_t>& dst, size_t max) {
  const size_t n = p_.in.len < max ? p_.in.len : max;
  const size_t at = dst.size();
  dst.resize(at + n);
  return sim_ring_read(&p_.in, dst.data() + at, n);
}

}  // namespace sim
}  // namespace tilde

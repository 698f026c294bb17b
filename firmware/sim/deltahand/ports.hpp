// The virtual DeltaHand's serial ports on the host side: the C++ face of
// firmware/sim/common/sim_port.h, which telehand_sim uses too (pty, tcp:PORT,
// dev:PATH; output buffered 1 MiB, discarded while nobody is connected; input read
// while less than 64 KiB wait to be taken).
#pragma once

#include <stddef.h>
#include <stdint.h>
#include <sys/select.h>

#include <string>
#include <vector>

#include "common/sim_port.h"
#include "common/sim_util.h"

namespace tilde {
namespace sim {

using PortSpec = sim_port_spec_t;

inline PortSpec port_spec(sim_port_kind_t kind) {
  PortSpec s{};
  s.kind = kind;
  return s;
}

// "pty", "tcp:PORT", "dev:PATH", "stdin", each where allowed. False on anything else.
inline bool parse_port_spec(const std::string& s, bool allow_pty, bool allow_dev, bool allow_stdin, PortSpec& out) {
  return sim_parse_port_spec(s.c_str(), allow_pty, allow_dev, allow_stdin, &out) == 0;
}

inline double wall_now() { return sim_wall_now(); }

class SerialPort {
 public:
  SerialPort(std::string label, const PortSpec& spec, bool verbose);
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Creates the pty / listening socket / opens the device. Throws std::runtime_error.
  void open();
  // The banner's name: "/dev/pts/7", "tcp:127.0.0.1:40123" or "dev:/dev/pts/3".
  std::string name() const;

  // Adds what to wait for; lowers *timeout_s (negative: none yet) for peer probes.
  void add_fds(fd_set& rd, fd_set& wr, int& maxfd, double& timeout_s) {
    sim_port_add_fds(&p_, &rd, &wr, &maxfd, &timeout_s);
  }
  // Serves what select() found: accepts, reads, writes.
  void service(const fd_set& rd, const fd_set& wr) { sim_port_service(&p_, &rd, &wr); }
  // A pty: checks now whether someone has opened it (before a slice, so no output is
  // lost to a port opened just now).
  void probe_peer(bool force) { sim_port_probe(&p_, force ? 1 : 0); }

  // Bytes the host sent, up to max; removed from the port.
  size_t take_input(std::vector<uint8_t>& dst, size_t max);
  size_t input_pending() const { return p_.in.len; }
  // Board output for the host: buffered, written as the peer takes it.
  void send(const uint8_t* data, size_t n) { sim_port_send(&p_, data, n); }
  void flush_output() { sim_port_flush(&p_); }

  bool peer() const { return p_.peer != 0; }
  uint64_t drops_nopeer() const { return p_.drops_nopeer; }
  uint64_t drops_overflow() const { return p_.drops_overflow; }
  uint64_t connects() const { return p_.connects; }
  size_t output_queued() const { return p_.out.len; }

 private:
  std::string label_;
  sim_port_t p_;
};

}  // namespace sim
}  // namespace tilde

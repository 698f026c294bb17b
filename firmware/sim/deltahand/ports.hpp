// The virtual DeltaHand's serial ports on the host side, as in telehand_sim:
//   pty       a pseudo-terminal in raw mode; it stays for the harness's whole life.
//             When the host closes it, reads give EIO and the port waits (checking
//             every 10 ms, and before every slice) for the next open.
//   tcp:PORT  a TCP socket on 127.0.0.1 (0: a free port), one client at a time; a new
//             connection replaces the old one.
//   dev:PATH  an existing tty (the virtual TeleHand's UART1 pty, a USB-serial adapter),
//             opened in raw mode; always counted as connected.
// While nobody is connected, board output is discarded (counted as nopeer), and what
// was buffered for a peer that left is dropped too. Output waits in a 1 MiB buffer for
// a slow reader (beyond: dropped and counted); input is read while less than 64 KiB
// wait to be taken.
#pragma once

#include <stddef.h>
#include <stdint.h>
#include <sys/select.h>

#include <deque>
#include <string>
#include <vector>

namespace tilde {
namespace sim {

enum class PortKind { PTY, TCP, DEV, STDIN };

struct PortSpec {
  PortKind kind = PortKind::PTY;
  uint16_t tcp_port = 0;
  std::string path;
};

// "pty", "tcp:PORT", "dev:PATH", "stdin", each where allowed. False on anything else.
bool parse_port_spec(const std::string& s, bool allow_pty, bool allow_dev, bool allow_stdin, PortSpec& out);

// Shared helpers (also used by the control channel).
int set_nonblock(int fd);
// Raw 8N1, no echo, no line discipline. False (errno set) on failure.
bool set_raw_mode(int fd);
// Listening socket on 127.0.0.1:port (0: any free one); *bound gets the port. -1 on error.
int tcp_listen(uint16_t port, uint16_t* bound);
double wall_now();

class SerialPort {
 public:
  static constexpr size_t kOutCap = 1U << 20U;
  static constexpr size_t kInCap = 1U << 16U;

  SerialPort(std::string label, PortSpec spec, bool verbose);
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Creates the pty / listening socket / opens the device. Throws std::runtime_error.
  void open();
  // The banner's name: "/dev/pts/7", "tcp:127.0.0.1:40123" or "dev:/dev/pts/3".
  std::string name() const;

  // Adds what to wait for; lowers *timeout_s (negative: none yet) for peer probes.
  void add_fds(fd_set& rd, fd_set& wr, int& maxfd, double& timeout_s);
  // Serves what select() found: accepts, reads, writes.
  void service(const fd_set& rd, const fd_set& wr);
  // A pty: checks now whether someone has opened it (before a slice, so no output is
  // lost to a port opened just now).
  void probe_peer(bool force);

  // Bytes the host sent, up to max; removed from the port.
  size_t take_input(std::vector<uint8_t>& dst, size_t max);
  size_t input_pending() const { return in_.size(); }
  // Board output for the host: buffered, written as the peer takes it.
  void send(const uint8_t* data, size_t n);
  void flush_output();

  bool peer() const { return peer_; }
  uint64_t drops_nopeer() const { return drops_nopeer_; }
  uint64_t drops_overflow() const { return drops_overflow_; }
  uint64_t connects() const { return connects_; }
  size_t output_queued() const { return out_.size(); }

 private:
  void lost_peer();
  void accept_client();
  void read_input();

  std::string label_;
  PortSpec spec_;
  bool verbose_;
  int fd_ = -1;
  int listen_fd_ = -1;
  std::string pty_name_;
  bool peer_ = false;
  double next_probe_ = 0.0;
  bool want_write_ = false;
  std::deque<uint8_t> out_;
  std::vector<uint8_t> in_;
  uint64_t drops_nopeer_ = 0;
  uint64_t drops_overflow_ = 0;
  uint64_t connects_ = 0;
};

}  // namespace sim
}  // namespace tilde

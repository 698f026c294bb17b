#include "ports.hpp"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <stdexcept>
#include <utility>

namespace tilde {
namespace sim {

namespace {

constexpr double kPeerProbeS = 0.010;

bool parse_u16(const std::string& s, uint16_t& out) {
  if (s.empty() || s.size() > 5U) {
    return false;
  }
  unsigned long v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') {
      return false;
    }
    v = v * 10U + static_cast<unsigned long>(c - '0');
  }
  if (v > 65535U) {
    return false;
  }
  out = static_cast<uint16_t>(v);
  return true;
}

std::string errno_text() { return strerror(errno); }

}  // namespace

bool parse_port_spec(const std::string& s, bool allow_pty, bool allow_dev, bool allow_stdin, PortSpec& out) {
  if (allow_pty && s == "pty") {
    out = PortSpec{PortKind::PTY, 0, ""};
    return true;
  }
  if (allow_stdin && s == "stdin") {
    out = PortSpec{PortKind::STDIN, 0, ""};
    return true;
  }
  if (s.rfind("tcp:", 0) == 0) {
    uint16_t p = 0;
    if (!parse_u16(s.substr(4), p)) {
      return false;
    }
    out = PortSpec{PortKind::TCP, p, ""};
    return true;
  }
  if (allow_dev && s.rfind("dev:", 0) == 0 && s.size() > 4U) {
    out = PortSpec{PortKind::DEV, 0, s.substr(4)};
    return true;
  }
  return false;
}

int set_nonblock(int fd) {
  const int fl = fcntl(fd, F_GETFL);
  return fl < 0 ? -1 : fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

bool set_raw_mode(int fd) {
  struct termios t;
  if (tcgetattr(fd, &t) != 0) {
    return false;
  }
  t.c_iflag &= ~static_cast<tcflag_t>(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF);
  t.c_oflag &= ~static_cast<tcflag_t>(OPOST);
  t.c_lflag &= ~static_cast<tcflag_t>(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
  t.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB);
  t.c_cflag |= static_cast<tcflag_t>(CS8 | CLOCAL | CREAD);
  t.c_cc[VMIN] = 1;
  t.c_cc[VTIME] = 0;
  return tcsetattr(fd, TCSANOW, &t) == 0;
}

int tcp_listen(uint16_t port, uint16_t* bound) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) {
    return -1;
  }
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  struct sockaddr_in a;
  memset(&a, 0, sizeof a);
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (bind(fd, reinterpret_cast<struct sockaddr*>(&a), sizeof a) != 0 || listen(fd, 4) != 0) {
    const int e = errno;
    close(fd);
    errno = e;
    return -1;
  }
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<struct sockaddr*>(&a), &len);
  *bound = ntohs(a.sin_port);
  set_nonblock(fd);
  return fd;
}

double wall_now() {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec) * 1e-9;
}

SerialPort::SerialPort(std::string label, PortSpec spec, bool verbose)
    : label_(std::move(label)), spec_(std::move(spec)), verbose_(verbose) {}

SerialPort::~SerialPort() {
  if (fd_ >= 0) {
    close(fd_);
  }
  if (listen_fd_ >= 0) {
    close(listen_fd_);
  }
}

void SerialPort::open() {
  if (spec_.kind == PortKind::PTY) {
    const int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0) {
      throw std::runtime_error("cannot create a pty for " + label_ + ": " + errno_text());
    }
    const char* name = ptsname(m);
    if (name == nullptr) {
      throw std::runtime_error("ptsname: " + errno_text());
    }
    pty_name_ = name;
    // Raw mode sticks to the pty across reopenings. Opening and closing the slave once
    // also puts the master into its hang-up state (POLLHUP, EIO) until someone opens
    // the slave: a never-opened slave shows nothing.
    const int s = ::open(pty_name_.c_str(), O_RDWR | O_NOCTTY);
    if (s < 0) {
      throw std::runtime_error("cannot open " + pty_name_ + ": " + errno_text());
    }
    const bool raw = set_raw_mode(s);
    close(s);
    if (!raw) {
      throw std::runtime_error("cannot set raw mode on " + pty_name_ + ": " + errno_text());
    }
    set_nonblock(m);
    fd_ = m;
    peer_ = false;
  } else if (spec_.kind == PortKind::TCP) {
    listen_fd_ = tcp_listen(spec_.tcp_port, &spec_.tcp_port);
    if (listen_fd_ < 0) {
      throw std::runtime_error("cannot listen on 127.0.0.1:" + std::to_string(spec_.tcp_port) + " for " + label_ +
                               ": " + errno_text());
    }
  } else if (spec_.kind == PortKind::DEV) {
    const int fd = ::open(spec_.path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
      throw std::runtime_error("cannot open " + spec_.path + " for " + label_ + ": " + errno_text());
    }
    if (!set_raw_mode(fd)) {
      const std::string e = errno_text();
      close(fd);
      throw std::runtime_error("cannot set raw mode on " + spec_.path + ": " + e);
    }
    fd_ = fd;
    peer_ = true;
    connects_ = 1;
  } else {
    throw std::runtime_error(label_ + " cannot be stdin");
  }
}

std::string SerialPort::name() const {
  switch (spec_.kind) {
    case PortKind::PTY: return pty_name_;
    case PortKind::TCP: return "tcp:127.0.0.1:" + std::to_string(spec_.tcp_port);
    case PortKind::DEV: return "dev:" + spec_.path;
    case PortKind::STDIN: return "stdin";
  }
  return "?";
}

void SerialPort::lost_peer() {
  peer_ = false;
  want_write_ = false;
  drops_nopeer_ += out_.size();
  out_.clear();
  if (spec_.kind == PortKind::PTY) {
    tcflush(fd_, TCIOFLUSH);  // nothing stale for the next one to open it
    next_probe_ = wall_now() + kPeerProbeS;
  } else if (spec_.kind == PortKind::TCP) {
    close(fd_);
    fd_ = -1;
  } else {
    next_probe_ = wall_now() + kPeerProbeS;  // a device: try again later
  }
  if (verbose_) {
    fprintf(stderr, "deltahand_sim: %s: peer gone\n", label_.c_str());
  }
}

void SerialPort::probe_peer(bool force) {
  if (peer_ || fd_ < 0 || spec_.kind == PortKind::TCP) {
    return;
  }
  const double now = wall_now();
  if (!force && now < next_probe_) {
    return;
  }
  struct pollfd pf = {fd_, POLLIN, 0};
  if (poll(&pf, 1, 0) >= 0 && (pf.revents & POLLHUP) == 0) {
    peer_ = true;
    ++connects_;
    if (verbose_) {
      fprintf(stderr, "deltahand_sim: %s: peer connected\n", label_.c_str());
    }
  } else {
    next_probe_ = now + kPeerProbeS;
  }
}

void SerialPort::add_fds(fd_set& rd, fd_set& wr, int& maxfd, double& timeout_s) {
  auto add = [&maxfd](int fd, fd_set& set) {
    if (fd >= 0 && fd < FD_SETSIZE) {
      FD_SET(fd, &set);
      if (fd > maxfd) {
        maxfd = fd;
      }
    }
  };
  probe_peer(false);
  if (!peer_ && spec_.kind != PortKind::TCP) {
    const double left = next_probe_ - wall_now();
    if (timeout_s < 0.0 || left < timeout_s) {
      timeout_s = left > 0.0 ? left : 0.0;
    }
  }
  if (listen_fd_ >= 0) {
    add(listen_fd_, rd);
  }
  if (fd_ >= 0 && peer_ && in_.size() < kInCap) {
    add(fd_, rd);
  }
  if (fd_ >= 0 && peer_ && want_write_) {
    add(fd_, wr);
  }
}

void SerialPort::accept_client() {
  const int fd = accept(listen_fd_, nullptr, nullptr);
  if (fd < 0) {
    return;
  }
  if (fd_ >= 0) {  // the newest connection wins
    close(fd_);
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  set_nonblock(fd);
  fd_ = fd;
  peer_ = true;
  want_write_ = false;
  ++connects_;
  if (verbose_) {
    fprintf(stderr, "deltahand_sim: %s: client connected\n", label_.c_str());
  }
}

void SerialPort::read_input() {
  uint8_t buf[4096];
  while (fd_ >= 0 && in_.size() < kInCap) {
    const size_t room = kInCap - in_.size();
    const ssize_t n = read(fd_, buf, room < sizeof buf ? room : sizeof buf);
    if (n > 0) {
      in_.insert(in_.end(), buf, buf + n);
      if (!peer_) {  // data can only come from an open slave
        peer_ = true;
        ++connects_;
      }
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return;
    }
    if (n < 0 && errno == EINTR) {
      continue;
    }
    lost_peer();  // pty: EIO once the slave is closed; TCP: EOF or an error
    return;
  }
}

void SerialPort::service(const fd_set& rd, const fd_set& wr) {
  if (listen_fd_ >= 0 && FD_ISSET(listen_fd_, &rd)) {
    accept_client();
  } else if (fd_ >= 0 && FD_ISSET(fd_, &rd)) {
    read_input();
  }
  if (fd_ >= 0 && FD_ISSET(fd_, &wr)) {
    flush_output();
  }
}

size_t SerialPort::take_input(std::vector<uint8_t>& dst, size_t max) {
  const size_t n = in_.size() < max ? in_.size() : max;
  dst.insert(dst.end(), in_.begin(), in_.begin() + static_cast<std::ptrdiff_t>(n));
  in_.erase(in_.begin(), in_.begin() + static_cast<std::ptrdiff_t>(n));
  return n;
}

void SerialPort::send(const uint8_t* data, size_t n) {
  if (!peer_) {
    drops_nopeer_ += n;
    return;
  }
  const size_t room = kOutCap - out_.size();
  const size_t k = n < room ? n : room;
  out_.insert(out_.end(), data, data + k);
  drops_overflow_ += n - k;
}

void SerialPort::flush_output() {
  want_write_ = false;
  uint8_t buf[8192];
  while (peer_ && fd_ >= 0 && !out_.empty()) {
    const size_t n = out_.size() < sizeof buf ? out_.size() : sizeof buf;
    std::copy(out_.begin(), out_.begin() + static_cast<std::ptrdiff_t>(n), buf);
    const ssize_t w = spec_.kind == PortKind::TCP ? ::send(fd_, buf, n, MSG_NOSIGNAL) : write(fd_, buf, n);
    if (w > 0) {
      out_.erase(out_.begin(), out_.begin() + w);
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      want_write_ = true;
      return;
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else {
      lost_peer();
      return;
    }
  }
}

}  // namespace sim
}  // namespace tilde

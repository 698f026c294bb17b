#include "control.hpp"

#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <stdexcept>
#include <utility>

namespace tilde {
namespace sim {

ControlChannel::ControlChannel(PortSpec spec, int stdout_fd, Handler handler)
    : spec_(std::move(spec)), stdout_fd_(stdout_fd), handler_(std::move(handler)) {}

ControlChannel::~ControlChannel() {
  for (auto& c : clients_) {
    if (c->fd != STDIN_FILENO) {
      close(c->fd);
    }
  }
  if (listen_fd_ >= 0) {
    close(listen_fd_);
  }
}

void ControlChannel::open() {
  if (spec_.kind == PortKind::TCP) {
    listen_fd_ = tcp_listen(spec_.tcp_port, &spec_.tcp_port);
    if (listen_fd_ < 0) {
      throw std::runtime_error("cannot listen on 127.0.0.1:" + std::to_string(spec_.tcp_port) +
                               " for the control channel: " + strerror(errno));
    }
  } else if (spec_.kind == PortKind::STDIN) {
    auto c = std::make_unique<Client>();
    c->fd = STDIN_FILENO;
    c->out_fd = stdout_fd_;
    clients_.push_back(std::move(c));
  } else {
    throw std::runtime_error("the control channel is tcp:PORT or stdin");
  }
}

std::string ControlChannel::name() const {
  return spec_.kind == PortKind::TCP ? "tcp:127.0.0.1:" + std::to_string(spec_.tcp_port) : "stdin";
}

void ControlChannel::add_fds(fd_set& rd, int& maxfd) {
  auto add = [&](int fd) {
    if (fd >= 0 && fd < FD_SETSIZE) {
      FD_SET(fd, &rd);
      if (fd > maxfd) {
        maxfd = fd;
      }
    }
  };
  if (listen_fd_ >= 0) {
    add(listen_fd_);
  }
  for (auto& c : clients_) {
    if (c->buf.size() < kLineMax && !eof_) {
      add(c->fd);
    }
  }
}

void ControlChannel::reply(Client* c, const std::string& line) {
  if (c == nullptr) {
    return;
  }
  std::string out = line;
  out.push_back('\n');
  size_t off = 0;
  while (off < out.size()) {
    const ssize_t w = spec_.kind == PortKind::STDIN ? write(c->out_fd, out.data() + off, out.size() - off)
                                                    : send(c->out_fd, out.data() + off, out.size() - off, MSG_NOSIGNAL);
    if (w > 0) {
      off += static_cast<size_t>(w);
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      struct pollfd pf = {c->out_fd, POLLOUT, 0};
      poll(&pf, 1, 100);
    } else {
      return;  // the client went away; its read side will notice
    }
  }
}

void ControlChannel::process(Client& c) {
  while (!paused_) {
    const size_t nl = c.buf.find('\n');
    if (nl == std::string::npos) {
      if (c.buf.size() >= kLineMax) {  // over-long: reject it, skip to its end
        if (!c.discard) {
          reply(&c, "err line too long");
        }
        c.buf.clear();
        c.discard = true;
      }
      return;
    }
    std::string line = c.buf.substr(0, nl);
    c.buf.erase(0, nl + 1);
    if (c.discard) {
      c.discard = false;
      continue;
    }
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) {
      line.pop_back();
    }
    if (line.find_first_not_of(" \t") == std::string::npos) {
      continue;  // blank lines get no reply
    }
    if (handler_(c, line)) {
      paused_ = true;
      waiting_ = &c;
    }
  }
}

void ControlChannel::resume() {
  paused_ = false;
  waiting_ = nullptr;
  for (size_t i = 0; i < clients_.size() && !paused_; ++i) {
    process(*clients_[i]);
  }
}

void ControlChannel::read_client(size_t i) {
  Client& c = *clients_[i];
  char buf[4096];
  const size_t room = kLineMax - c.buf.size();
  const ssize_t n = read(c.fd, buf, room < sizeof buf ? room : sizeof buf);
  if (n > 0) {
    c.buf.append(buf, static_cast<size_t>(n));
    process(c);
    return;
  }
  if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
    return;
  }
  if (spec_.kind == PortKind::STDIN) {
    eof_ = true;  // quit once what it sent is done
    return;
  }
  if (waiting_ == &c) {
    waiting_ = nullptr;  // the run goes on; nobody waits for the reply
  }
  close(c.fd);
  clients_.erase(clients_.begin() + static_cast<std::ptrdiff_t>(i));
}

void ControlChannel::accept_client() {
  const int fd = accept(listen_fd_, nullptr, nullptr);
  if (fd < 0) {
    return;
  }
  if (clients_.size() >= kMaxClients) {
    static const char kMsg[] = "err too many control clients\n";
    if (send(fd, kMsg, sizeof kMsg - 1U, MSG_NOSIGNAL) < 0) {
      // nothing to do
    }
    close(fd);
    return;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  auto c = std::make_unique<Client>();
  c->fd = fd;
  c->out_fd = fd;
  clients_.push_back(std::move(c));
}

void ControlChannel::service(const fd_set& rd) {
  if (listen_fd_ >= 0 && FD_ISSET(listen_fd_, &rd)) {
    accept_client();
  }
  // Backwards: read_client() may remove the client it reads.
  for (size_t i = clients_.size(); i-- > 0;) {
    if (FD_ISSET(clients_[i]->fd, &rd)) {
      read_client(i);
    }
  }
}

}  // namespace sim
}  // namespace tilde

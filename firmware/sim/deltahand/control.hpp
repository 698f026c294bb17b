// The control channel: lines of text, one reply line per command. TCP on 127.0.0.1
// (up to 8 clients at once) or stdin (replies on stdout). A command may defer its
// reply (run): until resume(), no further line is handled, from any client, so
// commands sent meanwhile wait. Lines longer than 16 KiB are rejected whole.
#pragma once

#include <stddef.h>
#include <sys/select.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "ports.hpp"

namespace tilde {
namespace sim {

class ControlChannel {
 public:
  struct Client {
    int fd = -1;
    int out_fd = -1;
    std::string buf;
    bool discard = false;
  };
  // Handles one line (not empty); returns true if the reply is deferred.
  using Handler = std::function<bool(Client& c, const std::string& line)>;

  static constexpr size_t kMaxClients = 8;
  static constexpr size_t kLineMax = 16384;

  ControlChannel(PortSpec spec, int stdout_fd, Handler handler);
  ~ControlChannel();
  ControlChannel(const ControlChannel&) = delete;
  ControlChannel& operator=(const ControlChannel&) = delete;

  void open();  // throws std::runtime_error
  std::string name() const;

  void add_fds(fd_set& rd, int& maxfd);
  void service(const fd_set& rd);
  void reply(Client* c, const std::string& line);
  // A deferred reply was sent (or its client left): handle the lines that waited.
  void resume();
  bool paused() const { return paused_; }
  // The client whose reply is deferred, null if none or it left.
  Client* waiting() const { return waiting_; }
  // stdin mode: stdin reached its end.
  bool eof() const { return eof_; }

 private:
  void process(Client& c);
  void read_client(size_t i);
  void accept_client();

  PortSpec spec_;
  int stdout_fd_;
  Handler handler_;
  int listen_fd_ = -1;
  std::vector<std::unique_ptr<Client>> clients_;
  bool paused_ = false;
  Client* waiting_ = nullptr;
  bool eof_ = false;
};

}  // namespace sim
}  // namespace tilde

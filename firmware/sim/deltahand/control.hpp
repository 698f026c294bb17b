// The control channel: the C++ face of firmware/sim/common/sim_ctrl.h, which
// telehand_sim uses too. Lines of text, one reply line per command; TCP on 127.0.0.1
// (up to 8 clients) or stdin (replies on stdout). A command may defer its reply (run):
// until resume(), no further line is handled, from any client.
#pragma once

#include <stddef.h>
#include <sys/select.h>

#include <functional>
#include <string>

#include "common/sim_ctrl.h"
#include "ports.hpp"

namespace tilde {
namespace sim {

class ControlChannel {
 public:
  using Client = sim_ctrl_client_t;
  // Handles one line (not empty); returns true if the reply is deferred.
  using Handler = std::function<bool(Client& c, const std::string& line)>;

  ControlChannel(const PortSpec& spec, int stdout_fd, Handler handler);
  ~ControlChannel();
  ControlChannel(const ControlChannel&) = delete;
  ControlChannel& operator=(const ControlChannel&) = delete;

  void open();  // throws std::runtime_error
  std::string name() const;

  void add_fds(fd_set& rd, int& maxfd) { sim_ctrl_add_fds(&c_, &rd, &maxfd); }
  void service(const fd_set& rd) { sim_ctrl_service(&c_, &rd); }
  void reply(Client* c, const std::string& line) { sim_ctrl_reply(&c_, c, "%s", line.c_str()); }
  // A deferred reply was sent (or its client left): handle the lines that waited.
  void resume() { sim_ctrl_resume(&c_); }
  bool paused() const { return c_.paused != 0; }
  // The client whose reply is deferred, null if none or it left.
  Client* waiting() const { return c_.waiting; }
  // stdin mode: stdin reached its end.
  bool eof() const { return c_.eof != 0; }

 private:
  static int on_line(void* ctx, sim_ctrl_client_t* c, char* line);

  Handler handler_;
  sim_ctrl_t c_;
};

}  // namespace sim
}  // namespace tilde

// What both virtual boards share (firmware/sim/common) on its own: rings, the port and
// number parsing, the trace's lines, the control channel's lines and held replies.
// Built into tilde_tests_deltahand_sim (firmware/sim/deltahand/CMakeLists.txt).
#include <doctest/doctest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "common/sim_ctrl.h"
#include "common/sim_port.h"
#include "common/sim_ring.h"
#include "common/sim_trace.h"
#include "common/sim_util.h"

namespace {

std::string read_file(const char* path) {
  std::string out;
  FILE* f = fopen(path, "rb");
  if (f == nullptr) {
    return out;
  }
  char buf[512];
  size_t n = 0;
  while ((n = fread(buf, 1, sizeof buf, f)) > 0) {
    out.append(buf, n);
  }
  fclose(f);
  return out;
}

// The lines a control channel handled, and which one holds the rest.
struct Lines {
  std::vector<std::string> seen;
  std::string hold_on;
};

int on_line(void* ctx, sim_ctrl_client_t* c, char* line) {
  (void)c;
  Lines& l = *static_cast<Lines*>(ctx);
  l.seen.emplace_back(line);
  return l.seen.back() == l.hold_on ? 1 : 0;
}

}  // namespace

TEST_CASE("sim common: a ring keeps order across its wrap and refuses what does not fit") {
  sim_ring_t r;
  sim_ring_init(&r, 8);
  const uint8_t a[6] = {1, 2, 3, 4, 5, 6};
  CHECK_EQ(sim_ring_write(&r, a, 6), 6U);
  uint8_t out[8] = {};
  CHECK_EQ(sim_ring_read(&r, out, 4), 4U);
  CHECK_EQ(sim_ring_write(&r, a, 6), 6U);  // wraps
  CHECK_EQ(sim_ring_write(&r, a, 6), 0U);  // full
  CHECK_FALSE(sim_ring_push(&r, 9));
  CHECK_EQ(sim_ring_read(&r, out, 8), 8U);
  const uint8_t want[8] = {5, 6, 1, 2, 3, 4, 5, 6};
  CHECK(memcmp(out, want, 8) == 0);
  CHECK_EQ(r.len, 0U);
  sim_ring_free(&r);
}

TEST_CASE("sim common: port specs and numbers are parsed strictly") {
  sim_port_spec_t s;
  CHECK_EQ(sim_parse_port_spec("tcp:40123", 1, 0, 0, &s), 0);
  CHECK_EQ(s.kind, SIM_PORT_TCP);
  CHECK_EQ(s.tcp_port, 40123U);
  CHECK_EQ(sim_parse_port_spec("tcp:65536", 1, 0, 0, &s), -1);
  CHECK_EQ(sim_parse_port_spec("tcp:", 1, 0, 0, &s), -1);
  CHECK_EQ(sim_parse_port_spec("pty", 0, 0, 1, &s), -1);  // where not allowed
  CHECK_EQ(sim_parse_port_spec("stdin", 0, 0, 1, &s), 0);
  CHECK_EQ(s.kind, SIM_PORT_STDIN);
  CHECK_EQ(sim_parse_port_spec("dev:/dev/pts/3", 1, 1, 0, &s), 0);
  CHECK_EQ(std::string(s.path), "/dev/pts/3");
  CHECK_EQ(sim_parse_port_spec("dev:/dev/pts/3", 1, 0, 0, &s), -1);
  uint64_t v = 0;
  CHECK_EQ(sim_parse_u64("0x10", 100, &v), 0);
  CHECK_EQ(v, 16U);
  CHECK_EQ(sim_parse_u64("101", 100, &v), -1);
  CHECK_EQ(sim_parse_u64("-1", 100, &v), -1);
  CHECK_EQ(sim_parse_u64("+1", 100, &v), -1);
  CHECK_EQ(sim_parse_u64("1x", 100, &v), -1);
  CHECK_EQ(sim_parse_u64("", 100, &v), -1);
}

TEST_CASE("sim common: trace lines carry the caller's stamp") {
  char path[] = "/tmp/tilde_sim_trace_XXXXXX";
  const int fd = mkstemp(path);
  REQUIRE(fd >= 0);
  close(fd);
  sim_trace_t t{};
  sim_trace_byte(&t, 1, "tx0", 0xab);  // no file: nothing
  REQUIRE(sim_trace_open(&t, path) == 0);
  sim_trace_byte(&t, 160, "tx0", 0xab);
  sim_trace_line(&t, 7, "adc %d %u", 3, 2500U);
  sim_trace_wall(&t, 8, 100, 200);
  CHECK(read_file(path).empty());  // buffered until a flush
  sim_trace_close(&t);
  CHECK_EQ(read_file(path), "160 tx0 ab\n7 adc 3 2500\n8 wall 100 200\n");
  unlink(path);
}

TEST_CASE("sim common: the control channel handles lines in order and holds the rest while asked") {
  Lines lines;
  lines.hold_on = "run 5";
  sim_port_spec_t spec;
  REQUIRE(sim_parse_port_spec("tcp:0", 0, 0, 1, &spec) == 0);
  sim_ctrl_t ctrl;
  sim_ctrl_init(&ctrl, &spec, -1, on_line, &lines);
  char err[256];
  REQUIRE(sim_ctrl_open(&ctrl, err, sizeof err) == 0);
  const int peer = socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(peer >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(ctrl.spec.tcp_port);
  REQUIRE(connect(peer, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0);
  fd_set rd;
  FD_ZERO(&rd);
  FD_SET(ctrl.listen_fd, &rd);
  sim_ctrl_service(&ctrl, &rd);  // accepts
  REQUIRE(ctrl.clients[0] != nullptr);
  const char in[] = "time \r\n \t\nrun 5\nstats\n";
  REQUIRE(write(peer, in, sizeof in - 1) == static_cast<ssize_t>(sizeof in - 1));
  FD_ZERO(&rd);
  FD_SET(ctrl.clients[0]->fd, &rd);
  sim_ctrl_service(&ctrl, &rd);
  CHECK_EQ(lines.seen, std::vector<std::string>{"time", "run 5"});  // trimmed, blank skipped, then held
  CHECK(ctrl.paused);
  REQUIRE(ctrl.waiting == ctrl.clients[0]);
  sim_ctrl_reply(&ctrl, ctrl.waiting, "ok %d", 5);
  sim_ctrl_resume(&ctrl);
  CHECK_EQ(lines.seen.size(), 3U);
  CHECK_EQ(lines.seen.back(), "stats");
  char buf[64] = {};
  CHECK_EQ(read(peer, buf, sizeof buf - 1), 5);
  CHECK_EQ(std::string(buf), "ok 5\n");
  close(peer);
  sim_ctrl_close(&ctrl);
}

#include "common/sim_port.h"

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
#include <unistd.h>

#include "common/sim_util.h"

#define PEER_PROBE_S 0.010 /* how often a port without a peer is checked */

int sim_parse_port_spec(const char* s, int allow_pty, int allow_dev, int allow_stdin, sim_port_spec_t* out) {
  memset(out, 0, sizeof *out);
  if (allow_pty && strcmp(s, "pty") == 0) {
    out->kind = SIM_PORT_PTY;
    return 0;
  }
  if (allow_stdin && strcmp(s, "stdin") == 0) {
    out->kind = SIM_PORT_STDIN;
    return 0;
  }
  if (strncmp(s, "tcp:", 4) == 0) {
    const char* d = s + 4;
    const size_t n = strlen(d);
    unsigned long v = 0;
    if (n == 0 || n > 5) {
      return -1;
    }
    for (size_t i = 0; i < n; ++i) {
      if (d[i] < '0' || d[i] > '9') {
        return -1;
      }
      v = v * 10U + (unsigned long)(d[i] - '0');
    }
    if (v > 65535U) {
      return -1;
    }
    out->kind = SIM_PORT_TCP;
    out->tcp_port = (uint16_t)v;
    return 0;
  }
  if (allow_dev && strncmp(s, "dev:", 4) == 0 && s[4] != '\0' && strlen(s + 4) < sizeof out->path) {
    out->kind = SIM_PORT_DEV;
    snprintf(out->path, sizeof out->path, "%s", s + 4);
    return 0;
  }
  return -1;
}

int sim_set_raw_mode(int fd) {
  struct termios t;
  if (tcgetattr(fd, &t) != 0) {
    return -1;
  }
  t.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF);
  t.c_oflag &= ~(tcflag_t)OPOST;
  t.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
  t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB);
  t.c_cflag |= (tcflag_t)(CS8 | CLOCAL | CREAD);
  t.c_cc[VMIN] = 1;
  t.c_cc[VTIME] = 0;
  return tcsetattr(fd, TCSANOW, &t) == 0 ? 0 : -1;
}

int sim_tcp_listen(uint16_t port, uint16_t* bound) {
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
  if (bind(fd, (struct sockaddr*)&a, sizeof a) != 0 || listen(fd, 4) != 0) {
    const int e = errno;
    close(fd);
    errno = e;
    return -1;
  }
  socklen_t len = sizeof a;
  getsockname(fd, (struct sockaddr*)&a, &len);
  *bound = ntohs(a.sin_port);
  sim_set_nonblock(fd);
  return fd;
}

int sim_tcp_accept(int listen_fd) {
  const int fd = accept(listen_fd, NULL, NULL);
  if (fd >= 0) {
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  }
  return fd;
}

void sim_port_init(sim_port_t* p, const char* label, const sim_port_spec_t* spec, int verbose) {
  memset(p, 0, sizeof *p);
  p->label = label;
  p->spec = *spec;
  p->verbose = verbose;
  p->fd = -1;
  p->listen_fd = -1;
}

static int fail(char* err, size_t cap, const char* what, const char* name) {
  snprintf(err, cap, "%s%s: %s", what, name, strerror(errno));
  return -1;
}

static int open_pty(sim_port_t* p, char* err, size_t cap) {
  const int m = posix_openpt(O_RDWR | O_NOCTTY);
  if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0) {
    return fail(err, cap, "cannot create a pty for ", p->label);
  }
  const char* name = ptsname(m);
  if (name == NULL) {
    return fail(err, cap, "ptsname", "");
  }
  snprintf(p->pty_name, sizeof p->pty_name, "%s", name);
  /* Raw mode sticks to the pty across reopenings. Opening and closing the slave once
   * also puts the master into its hang-up state (POLLHUP, EIO) until someone opens
   * the slave: a never-opened slave shows nothing. */
  const int s = open(p->pty_name, O_RDWR | O_NOCTTY);
  if (s < 0) {
    return fail(err, cap, "cannot open ", p->pty_name);
  }
  const int raw = sim_set_raw_mode(s);
  close(s);
  if (raw != 0) {
    return fail(err, cap, "cannot set raw mode on ", p->pty_name);
  }
  sim_set_nonblock(m);
  p->fd = m;
  p->peer = 0;
  return 0;
}

int sim_port_open(sim_port_t* p, char* err, size_t cap) {
  if (p->spec.kind == SIM_PORT_STDIN) {
    snprintf(err, cap, "%s cannot be stdin", p->label);
    return -1;
  }
  sim_ring_init(&p->out, SIM_PORT_OUT_BYTES);
  sim_ring_init(&p->in, SIM_PORT_IN_BYTES);
  if (p->spec.kind == SIM_PORT_PTY) {
    return open_pty(p, err, cap);
  }
  if (p->spec.kind == SIM_PORT_TCP) {
    p->listen_fd = sim_tcp_listen(p->spec.tcp_port, &p->spec.tcp_port);
    if (p->listen_fd < 0) {
      snprintf(err, cap, "cannot listen on 127.0.0.1:%u for %s: %s", (unsigned)p->spec.tcp_port, p->label,
               strerror(errno));
      return -1;
    }
    return 0;
  }
  const int fd = open(p->spec.path, O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (fd < 0) {
    snprintf(err, cap, "cannot open %s for %s: %s", p->spec.path, p->label, strerror(errno));
    return -1;
  }
  if (sim_set_raw_mode(fd) != 0) {
    const int e = errno;
    close(fd);
    errno = e;
    return fail(err, cap, "cannot set raw mode on ", p->spec.path);
  }
  p->fd = fd;
  p->peer = 1;
  p->connects = 1;
  return 0;
}

void sim_port_close(sim_port_t* p) {
  if (p->fd >= 0) {
    close(p->fd);
    p->fd = -1;
  }
  if (p->listen_fd >= 0) {
    close(p->listen_fd);
    p->listen_fd = -1;
  }
  sim_ring_free(&p->out);
  sim_ring_free(&p->in);
}

void sim_port_name(const sim_port_t* p, char* buf, size_t cap) {
  switch (p->spec.kind) {
    case SIM_PORT_PTY: snprintf(buf, cap, "%s", p->pty_name); return;
    case SIM_PORT_TCP: snprintf(buf, cap, "tcp:127.0.0.1:%u", (unsigned)p->spec.tcp_port); return;
    case SIM_PORT_DEV: snprintf(buf, cap, "dev:%s", p->spec.path); return;
    case SIM_PORT_STDIN: snprintf(buf, cap, "stdin"); return;
  }
  snprintf(buf, cap, "?");
}

static void lost_peer(sim_port_t* p) {
  p->peer = 0;
  p->want_write = 0;
  p->drops_nopeer += p->out.len;
  sim_ring_consume(&p->out, p->out.len);
  if (p->spec.kind == SIM_PORT_TCP) {
    close(p->fd);
    p->fd = -1;
  } else {
    if (p->spec.kind == SIM_PORT_PTY) {
      tcflush(p->fd, TCIOFLUSH); /* nothing stale for the next one to open it */
    }
    p->next_probe = sim_wall_now() + PEER_PROBE_S; /* a device: try again later */
  }
  if (p->verbose) {
    sim_info("%s: peer gone", p->label);
  }
}

void sim_port_probe(sim_port_t* p, int force) {
  if (p->peer || p->fd < 0 || p->spec.kind == SIM_PORT_TCP) {
    return;
  }
  const double now = sim_wall_now();
  if (!force && now < p->next_probe) {
    return;
  }
  /* The slave is open when the master does not report a hang-up. */
  struct pollfd pf = {.fd = p->fd, .events = POLLIN, .revents = 0};
  if (poll(&pf, 1, 0) >= 0 && !(pf.revents & POLLHUP)) {
    p->peer = 1;
    p->connects++;
    if (p->verbose) {
      sim_info("%s: peer connected", p->label);
    }
  } else {
    p->next_probe = now + PEER_PROBE_S;
  }
}

void sim_port_add_fds(sim_port_t* p, fd_set* rd, fd_set* wr, int* maxfd, double* timeout_s) {
  sim_port_probe(p, 0);
  if (!p->peer && p->spec.kind != SIM_PORT_TCP) {
    sim_timeout_min(timeout_s, p->next_probe - sim_wall_now());
  }
  if (p->listen_fd >= 0) {
    sim_fd_add(p->listen_fd, rd, maxfd);
  }
  if (p->fd >= 0 && p->peer && p->in.len < p->in.cap) {
    sim_fd_add(p->fd, rd, maxfd);
  }
  if (p->fd >= 0 && p->peer && p->want_write) {
    sim_fd_add(p->fd, wr, maxfd);
  }
}

static void accept_client(sim_port_t* p) {
  const int fd = sim_tcp_accept(p->listen_fd);
  if (fd < 0) {
    return;
  }
  if (p->fd >= 0) { /* the newest connection wins */
    close(p->fd);
  }
  sim_set_nonblock(fd);
  p->fd = fd;
  p->peer = 1;
  p->want_write = 0;
  p->connects++;
  if (p->verbose) {
    sim_info("%s: client connected", p->label);
  }
}

static void read_input(sim_port_t* p) {
  while (p->fd >= 0 && p->in.len < p->in.cap) {
    uint8_t* at = NULL;
    const size_t room = sim_ring_free_contig(&p->in, &at);
    const ssize_t n = read(p->fd, at, room);
    if (n > 0) {
      p->in.len += (size_t)n;
      if (!p->peer) { /* data can only come from an open slave */
        p->peer = 1;
        p->connects++;
      }
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return;
    }
    if (n < 0 && errno == EINTR) {
      continue;
    }
    lost_peer(p); /* pty: EIO once the slave is closed; TCP: EOF or an error */
    return;
  }
}

void sim_port_service(sim_port_t* p, const fd_set* rd, const fd_set* wr) {
  if (p->listen_fd >= 0 && FD_ISSET(p->listen_fd, rd)) {
    accept_client(p);
  } else if (p->fd >= 0 && FD_ISSET(p->fd, rd)) {
    read_input(p);
  }
  if (p->fd >= 0 && FD_ISSET(p->fd, wr)) {
    sim_port_flush(p);
  }
}

void sim_port_flush(sim_port_t* p) {
  p->want_write = 0;
  while (p->peer && p->fd >= 0 && p->out.len > 0) {
    const size_t n = sim_ring_contig(&p->out);
    const uint8_t* at = p->out.buf + p->out.head;
    const ssize_t w = p->spec.kind == SIM_PORT_TCP ? send(p->fd, at, n, MSG_NOSIGNAL) : write(p->fd, at, n);
    if (w > 0) {
      sim_ring_consume(&p->out, (size_t)w);
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      p->want_write = 1;
      return;
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else {
      lost_peer(p);
      return;
    }
  }
}

void sim_port_send(sim_port_t* p, const uint8_t* data, size_t n) {
  if (!p->peer) {
    p->drops_nopeer += n;
    return;
  }
  p->drops_overflow += n - sim_ring_write(&p->out, data, n);
}

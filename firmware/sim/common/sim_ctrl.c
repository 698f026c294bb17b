#include "common/sim_ctrl.h"

#include <errno.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/sim_util.h"

void sim_ctrl_init(sim_ctrl_t* c, const sim_port_spec_t* spec, int stdout_fd, sim_ctrl_handler_t handler,
                   void* ctx) {
  memset(c, 0, sizeof *c);
  c->spec = *spec;
  c->stdout_fd = stdout_fd;
  c->handler = handler;
  c->ctx = ctx;
  c->listen_fd = -1;
}

static sim_ctrl_client_t* add_client(sim_ctrl_t* c, int fd, int out_fd) {
  for (int i = 0; i < SIM_CTRL_MAX_CLIENTS; ++i) {
    if (c->clients[i] == NULL) {
      sim_ctrl_client_t* k = calloc(1, sizeof *k);
      if (k == NULL) {
        sim_die("out of memory");
      }
      k->fd = fd;
      k->out_fd = out_fd;
      c->clients[i] = k;
      return k;
    }
  }
  return NULL;
}

int sim_ctrl_open(sim_ctrl_t* c, char* err, size_t cap) {
  if (c->spec.kind == SIM_PORT_TCP) {
    c->listen_fd = sim_tcp_listen(c->spec.tcp_port, &c->spec.tcp_port);
    if (c->listen_fd < 0) {
      snprintf(err, cap, "cannot listen on 127.0.0.1:%u for the control channel: %s", (unsigned)c->spec.tcp_port,
               strerror(errno));
      return -1;
    }
    return 0;
  }
  if (c->spec.kind == SIM_PORT_STDIN) {
    add_client(c, STDIN_FILENO, c->stdout_fd);
    return 0;
  }
  snprintf(err, cap, "the control channel is tcp:PORT or stdin");
  return -1;
}

static void drop_client(sim_ctrl_t* c, int i) {
  sim_ctrl_client_t* k = c->clients[i];
  if (c->waiting == k) {
    c->waiting = NULL; /* the run goes on; nobody waits for the reply */
  }
  if (k->fd != STDIN_FILENO) {
    close(k->fd);
  }
  free(k);
  c->clients[i] = NULL;
}

void sim_ctrl_close(sim_ctrl_t* c) {
  for (int i = 0; i < SIM_CTRL_MAX_CLIENTS; ++i) {
    if (c->clients[i] != NULL) {
      drop_client(c, i);
    }
  }
  if (c->listen_fd >= 0) {
    close(c->listen_fd);
    c->listen_fd = -1;
  }
}

void sim_ctrl_name(const sim_ctrl_t* c, char* buf, size_t cap) {
  if (c->spec.kind == SIM_PORT_TCP) {
    snprintf(buf, cap, "tcp:127.0.0.1:%u", (unsigned)c->spec.tcp_port);
  } else {
    snprintf(buf, cap, "stdin");
  }
}

void sim_ctrl_add_fds(sim_ctrl_t* c, fd_set* rd, int* maxfd) {
  if (c->listen_fd >= 0) {
    sim_fd_add(c->listen_fd, rd, maxfd);
  }
  for (int i = 0; i < SIM_CTRL_MAX_CLIENTS; ++i) {
    if (c->clients[i] != NULL && c->clients[i]->len < sizeof c->clients[i]->buf && !c->eof) {
      sim_fd_add(c->clients[i]->fd, rd, maxfd);
    }
  }
}

void sim_ctrl_reply(sim_ctrl_t* c, sim_ctrl_client_t* to, const char* fmt, ...) {
  if (to == NULL) {
    return;
  }
  char line[SIM_CTRL_LINE_MAX];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(line, sizeof line - 1, fmt, ap);
  va_end(ap);
  if (n < 0) {
    return;
  }
  if ((size_t)n > sizeof line - 2) {
    n = (int)(sizeof line - 2);
  }
  line[n++] = '\n';
  size_t off = 0;
  while (off < (size_t)n) {
    const size_t left = (size_t)n - off;
    const ssize_t w = c->spec.kind == SIM_PORT_STDIN ? write(to->out_fd, line + off, left)
                                                     : send(to->out_fd, line + off, left, MSG_NOSIGNAL);
    if (w > 0) {
      off += (size_t)w;
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      struct pollfd pf = {.fd = to->out_fd, .events = POLLOUT, .revents = 0};
      poll(&pf, 1, 100);
    } else {
      return; /* the client went away; its read side will notice */
    }
  }
}

static int blank(const char* s) {
  for (; *s != '\0'; ++s) {
    if (*s != ' ' && *s != '\t') {
      return 0;
    }
  }
  return 1;
}

/* Handles the complete lines in a client's buffer, unless lines are held. */
static void process(sim_ctrl_t* c, sim_ctrl_client_t* k) {
  while (!c->paused) {
    char* nl = memchr(k->buf, '\n', k->len);
    if (nl == NULL) {
      if (k->len == sizeof k->buf) { /* over-long: reject it, skip to its end */
        if (!k->discard) {
          sim_ctrl_reply(c, k, "err line too long");
        }
        k->len = 0;
        k->discard = 1;
      }
      return;
    }
    char* end = nl;
    *nl = '\0';
    const size_t used = (size_t)(nl - k->buf) + 1U;
    while (end > k->buf && (end[-1] == '\r' || end[-1] == ' ' || end[-1] == '\t')) {
      *--end = '\0';
    }
    if (k->discard) {
      k->discard = 0;
    } else if (!blank(k->buf) && c->handler(c->ctx, k, k->buf) != 0) {
      c->paused = 1;
      c->waiting = k;
    }
    memmove(k->buf, k->buf + used, k->len - used);
    k->len -= used;
  }
}

void sim_ctrl_resume(sim_ctrl_t* c) {
  c->paused = 0;
  c->waiting = NULL;
  for (int i = 0; i < SIM_CTRL_MAX_CLIENTS && !c->paused; ++i) {
    if (c->clients[i] != NULL) {
      process(c, c->clients[i]);
    }
  }
}

static void read_client(sim_ctrl_t* c, int i) {
  sim_ctrl_client_t* k = c->clients[i];
  const ssize_t n = read(k->fd, k->buf + k->len, sizeof k->buf - k->len);
  if (n > 0) {
    k->len += (size_t)n;
    process(c, k);
    return;
  }
  if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
    return;
  }
  if (c->spec.kind == SIM_PORT_STDIN) {
    c->eof = 1; /* quit once what it sent is done */
    return;
  }
  drop_client(c, i);
}

static void accept_client(sim_ctrl_t* c) {
  const int fd = sim_tcp_accept(c->listen_fd);
  if (fd < 0) {
    return;
  }
  if (add_client(c, fd, fd) == NULL) {
    static const char msg[] = "err too many control clients\n";
    if (send(fd, msg, sizeof msg - 1, MSG_NOSIGNAL) < 0) {
      /* nothing to do */
    }
    close(fd);
  }
}

void sim_ctrl_service(sim_ctrl_t* c, const fd_set* rd) {
  if (c->listen_fd >= 0 && FD_ISSET(c->listen_fd, rd)) {
    accept_client(c);
  }
  for (int i = 0; i < SIM_CTRL_MAX_CLIENTS; ++i) {
    if (c->clients[i] != NULL && FD_ISSET(c->clients[i]->fd, rd)) {
      read_client(c, i);
    }
  }
}

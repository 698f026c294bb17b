/* A simulator's control channel: lines of text, one reply line per command. TCP on
 * 127.0.0.1 (up to 8 clients at once) or stdin (replies on stdout). The handler may
 * hold the lines that follow (a deferred `run` reply, `quit`): until
 * sim_ctrl_resume(), no further line is handled, from any client, so commands sent
 * meanwhile wait. Lines longer than 16 KiB are rejected whole; blank lines get no
 * reply. C, callable from C++. */
#ifndef TILDE_SIM_CTRL_H
#define TILDE_SIM_CTRL_H

#include <stddef.h>
#include <sys/select.h>

#include "common/sim_port.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_CTRL_MAX_CLIENTS 8
#define SIM_CTRL_LINE_MAX 16384

typedef struct {
  int fd;
  int out_fd; /* == fd for TCP, stdout for stdin */
  char buf[SIM_CTRL_LINE_MAX];
  size_t len;
  int discard; /* an over-long line is being skipped */
} sim_ctrl_client_t;

/* One line, trailing blanks cut, never blank. Nonzero: hold the lines that follow. */
typedef int (*sim_ctrl_handler_t)(void* ctx, sim_ctrl_client_t* c, char* line);

typedef struct {
  sim_port_spec_t spec; /* SIM_PORT_TCP or SIM_PORT_STDIN */
  int stdout_fd;
  sim_ctrl_handler_t handler;
  void* ctx;
  int listen_fd;
  sim_ctrl_client_t* clients[SIM_CTRL_MAX_CLIENTS];
  int paused;
  sim_ctrl_client_t* waiting; /* whose reply is held; NULL if none or it left */
  int eof;                    /* stdin reached its end */
} sim_ctrl_t;

void sim_ctrl_init(sim_ctrl_t* c, const sim_port_spec_t* spec, int stdout_fd, sim_ctrl_handler_t handler,
                   void* ctx);
/* 0, else -1 with a message. */
int sim_ctrl_open(sim_ctrl_t* c, char* err, size_t cap);
void sim_ctrl_close(sim_ctrl_t* c);
/* The banner's name: "tcp:127.0.0.1:40124" or "stdin". */
void sim_ctrl_name(const sim_ctrl_t* c, char* buf, size_t cap);

void sim_ctrl_add_fds(sim_ctrl_t* c, fd_set* rd, int* maxfd);
void sim_ctrl_service(sim_ctrl_t* c, const fd_set* rd);
/* One reply line (the newline is added); a NULL client is ignored. */
void sim_ctrl_reply(sim_ctrl_t* c, sim_ctrl_client_t* to, const char* fmt, ...) __attribute__((format(printf, 3, 4)));
/* The held reply went out (or its client left): handle the lines that waited. */
void sim_ctrl_resume(sim_ctrl_t* c);

#ifdef __cplusplus
}
#endif

#endif

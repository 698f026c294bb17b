/* A simulated board's serial port on the host side, for both virtual boards:
 *   pty       a pseudo-terminal in raw mode; it stays for the harness's whole life.
 *             When the host closes it, reads give EIO and the port waits (checking
 *             every 10 ms, and before every slice) for the next open.
 *   tcp:PORT  a TCP socket on 127.0.0.1 (0: a free port), one client at a time; a new
 *             connection replaces the old one.
 *   dev:PATH  an existing tty, opened in raw mode; always counted as connected.
 * While nobody is connected, board output is discarded (drops_nopeer), and what was
 * buffered for a peer that left is dropped too. Output waits in a 1 MiB ring for a
 * slow reader (beyond: drops_overflow); input is read while its 64 KiB ring has room.
 * Also the socket and pty helpers the control channels use. C, callable from C++. */
#ifndef TILDE_SIM_PORT_H
#define TILDE_SIM_PORT_H

#include <stddef.h>
#include <stdint.h>
#include <sys/select.h>

#include "common/sim_ring.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_PORT_OUT_BYTES ((size_t)1 << 20)
#define SIM_PORT_IN_BYTES ((size_t)1 << 16)

typedef enum { SIM_PORT_PTY, SIM_PORT_TCP, SIM_PORT_DEV, SIM_PORT_STDIN } sim_port_kind_t;

typedef struct {
  sim_port_kind_t kind;
  uint16_t tcp_port;
  char path[256]; /* dev:PATH */
} sim_port_spec_t;

/* "pty", "tcp:PORT" (decimal), "dev:PATH", "stdin", each where allowed: 0, else -1. */
int sim_parse_port_spec(const char* s, int allow_pty, int allow_dev, int allow_stdin, sim_port_spec_t* out);

/* Raw 8N1, no echo, no line discipline: 0, else -1 (errno set). */
int sim_set_raw_mode(int fd);
/* A non-blocking listening socket on 127.0.0.1:port (0: any free one); *bound gets
 * the port. -1 (errno set) on failure. */
int sim_tcp_listen(uint16_t port, uint16_t* bound);
/* The next connection with TCP_NODELAY, or -1. */
int sim_tcp_accept(int listen_fd);

typedef struct {
  const char* label; /* in messages: "UART0", "host" */
  sim_port_spec_t spec;
  int verbose;
  int fd;        /* pty master, TCP client or device; -1 when none */
  int listen_fd; /* TCP only */
  char pty_name[128];
  int peer;          /* someone has the other end open */
  double next_probe; /* no peer: next check (wall s) */
  int want_write;    /* the last write hit EAGAIN */
  sim_ring_t out;    /* board -> host */
  sim_ring_t in;     /* host -> board, not yet taken */
  uint64_t drops_nopeer, drops_overflow, connects;
} sim_port_t;

void sim_port_init(sim_port_t* p, const char* label, const sim_port_spec_t* spec, int verbose);
/* Creates the pty / listening socket / opens the device: 0, else -1 with a message. */
int sim_port_open(sim_port_t* p, char* err, size_t errcap);
void sim_port_close(sim_port_t* p);
/* The banner's name: "/dev/pts/7", "tcp:127.0.0.1:40123" or "dev:/dev/pts/3". */
void sim_port_name(const sim_port_t* p, char* buf, size_t cap);

/* What to wait for; lowers *timeout_s (negative: none yet) for peer checks. */
void sim_port_add_fds(sim_port_t* p, fd_set* rd, fd_set* wr, int* maxfd, double* timeout_s);
/* Serves what the wait found: accepts, reads, writes. */
void sim_port_service(sim_port_t* p, const fd_set* rd, const fd_set* wr);
/* No peer yet: checks whether someone opened it (force: now, else when due). */
void sim_port_probe(sim_port_t* p, int force);
/* Writes buffered output while the peer takes it. */
void sim_port_flush(sim_port_t* p);

/* Board output for the host. */
static inline void sim_port_send_byte(sim_port_t* p, uint8_t b) {
  if (!p->peer) {
    p->drops_nopeer++;
  } else if (!sim_ring_push(&p->out, b)) {
    p->drops_overflow++;
  }
}
void sim_port_send(sim_port_t* p, const uint8_t* data, size_t n);

#ifdef __cplusplus
}
#endif

#endif

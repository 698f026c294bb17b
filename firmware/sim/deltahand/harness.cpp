#include "harness.hpp"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include <cmath>
#include <stdexcept>

namespace tilde {
namespace sim {

namespace {

constexpr uint64_t kSliceNs = 250000;      // longest slice between IO checks
constexpr uint64_t kFastSliceNs = 1000000;  // fast mode: IO checks cost more than they matter
constexpr uint64_t kSliceRtNs = 50000;     // realtime: smallest step after a wait
constexpr uint64_t kRtMaxLagNs = 20000000;  // realtime: further behind, give the time up
constexpr double kTraceFlushS = 0.25;
constexpr size_t kBoardInputCap = 1U << 16U;  // bytes waiting in the board before ports are read again

void write_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    const ssize_t w = write(fd, s.data() + off, s.size() - off);
    if (w > 0) {
      off += static_cast<size_t>(w);
    } else if (w < 0 && errno == EINTR) {
      continue;
    } else {
      return;
    }
  }
}

}  // namespace

const char* mode_name(TimeMode m) {
  switch (m) {
    case TimeMode::REALTIME: return "realtime";
    case TimeMode::FAST: return "fast";
    case TimeMode::LOCKSTEP: return "lockstep";
  }
  return "?";
}

Harness::Harness(const HarnessOptions& options, int out_fd) : o_(options), out_fd_(out_fd) {}

Harness::~Harness() = default;

uint64_t Harness::time_ns() const {
  if (o_.mode == TimeMode::LOCKSTEP) {
    const uint64_t b = board_->now_ns();
    return b < lock_ns_ ? b : lock_ns_;
  }
  return board_->now_ns();
}

int Harness::run() {
  if (!o_.trace_path.empty() && !trace_.open(o_.trace_path)) {
    throw std::runtime_error("cannot open trace file '" + o_.trace_path + "': " + strerror(errno));
  }
  board_.reset(new Board(o_.board, trace_));
  host_.reset(new SerialPort("host", o_.host, o_.verbose));
  twin_.reset(new SerialPort("twin", o_.twin, o_.verbose));
  control_.reset(new ControlChannel(o_.control, out_fd_, [this](ControlChannel::Client& c, const std::string& l) {
    return handle(c, l);
  }));
  host_->open();
  twin_->open();
  control_->open();

  const ActuatorParams& p = o_.board.plant;
  trace_.line(0, "start board=virtual_deltahand mode=%s seed=%llu storage=%s vmax=%g dead_zone=%g tau_ms=%g "
              "backlash_um=%g load=%g",
              mode_name(o_.mode), static_cast<unsigned long long>(o_.board.seed),
              o_.board.storage_path.empty() ? "-" : o_.board.storage_path.c_str(), p.vmax_mm_s, p.dead_zone,
              p.tau_s * 1e3, p.backlash_mm * 1e3, p.load_per_s);
  if (o_.verbose && !o_.board.storage_path.empty() && board_->storage().started_blank()) {
    fprintf(stderr, "deltahand_sim: storage file '%s' does not exist yet: starting erased\n",
            o_.board.storage_path.c_str());
  }
  board_->power_on();

  write_all(out_fd_, "HOST " + host_->name() + "\nTWIN " + twin_->name() + "\nCONTROL " + control_->name() +
                         "\nREADY\n");

  wall_start_ = wall_now();
  trace_next_flush_ = wall_start_ + kTraceFlushS;
  int rc = loop();

  trace_.line(board_->now_ns(), "end");
  trace_.close();
  const double wall = wall_now() - wall_start_;
  const double sim_s = static_cast<double>(time_ns()) * 1e-9;
  const MotorChecker& ck = board_->checker();
  fprintf(stderr,
          "deltahand_sim: %.3f simulated s in %.3f s wall (%.2fx real time; %.2fx while running); "
          "%llu control steps, checker %llu commands, %llu violations%s%s\n",
          sim_s, wall, wall > 0.0 ? sim_s / wall : 0.0,
          busy_s_ > 0.0 ? static_cast<double>(busy_ns_) * 1e-9 / busy_s_ : 0.0,
          static_cast<unsigned long long>(board_->counters().control_steps),
          static_cast<unsigned long long>(ck.commands()), static_cast<unsigned long long>(ck.violations()),
          ck.violations() > 0U ? (" (first: " + ck.first() + ")").c_str() : "",
          sim_signal != 0 ? ", stopped by a signal" : "");
  if (rc == kExitOk && o_.fail_on_violation && ck.violations() > 0U) {
    rc = kExitViolation;
  }
  return rc;
}

void Harness::move_input() {
  if (board_->host_input_pending() < kBoardInputCap && host_->input_pending() > 0U) {
    scratch_.clear();
    host_->take_input(scratch_, kBoardInputCap);
    board_->host_input(scratch_.data(), scratch_.size());
  }
  if (board_->twin_wire_queued() < kBoardInputCap && twin_->input_pending() > 0U) {
    scratch_.clear();
    twin_->take_input(scratch_, kBoardInputCap);
    board_->twin_input(scratch_.data(), scratch_.size());
  }
}

void Harness::move_output() {
  std::vector<uint8_t>& h = board_->host_output();
  if (!h.empty()) {
    host_->send(h.data(), h.size());
    h.clear();
  }
  std::vector<uint8_t>& t = board_->twin_output();
  if (!t.empty()) {
    twin_->send(t.data(), t.size());
    t.clear();
  }
  host_->flush_output();
  twin_->flush_output();
}

void Harness::io_poll(double timeout_s) {
  fd_set rd;
  fd_set wr;
  FD_ZERO(&rd);
  FD_ZERO(&wr);
  int maxfd = -1;
  host_->add_fds(rd, wr, maxfd, timeout_s);
  twin_->add_fds(rd, wr, maxfd, timeout_s);
  control_->add_fds(rd, maxfd);
  if (trace_.enabled()) {
    sim_timeout_min(&timeout_s, trace_next_flush_ - wall_now());
  }
  const int n = sim_wait(maxfd, &rd, &wr, timeout_s);
  if (trace_.enabled() && wall_now() >= trace_next_flush_) {
    trace_.flush();
    trace_next_flush_ = wall_now() + kTraceFlushS;
  }
  if (n > 0) {
    // Port input first: bytes a client wrote before its `run` go in before it.
    host_->service(rd, wr);
    twin_->service(rd, wr);
  }
  // Every time, not only after an event: a port with a full buffer is not watched,
  // so with 64 KiB waiting no event would come to move them on (issue 21).
  move_input();
  if (n > 0) {
    control_->service(rd);
  }
}

void Harness::finish_run_if_due() {
  if (!run_pending_ || board_->now_ns() < run_target_ns_) {
    return;
  }
  run_pending_ = false;
  trace_.flush();
  move_output();  // what the run produced is on its way before the reply
  char buf[64];
  snprintf(buf, sizeof buf, "ok %llu", static_cast<unsigned long long>(time_ns() / 1000U));
  control_->reply(control_->waiting(), buf);
  control_->resume();
}

int Harness::loop() {
  pace_.ticks_per_s = 1e9;
  pace_.slice_min = kSliceRtNs;
  pace_.slice_max = kSliceNs;
  pace_.max_lag = kRtMaxLagNs;
  pace_.verbose = o_.verbose ? 1 : 0;
  sim_pace_start(&pace_, board_->now_ns());
  for (;;) {
    if (sim_signal != 0 || quit_) {
      return kExitOk;
    }
    const uint64_t now = board_->now_ns();
    if (o_.limit_ns != 0U && time_ns() >= o_.limit_ns) {
      return kExitOk;
    }
    finish_run_if_due();
    if (quit_) {
      return kExitOk;
    }
    if (control_->eof() && !run_pending_) {
      return kExitOk;  // stdin closed and all it asked for is done
    }

    uint64_t stop = now;
    double wait_s = 0.0;
    if (o_.mode == TimeMode::FAST) {
      stop = now + kFastSliceNs;
    } else if (o_.mode == TimeMode::LOCKSTEP) {
      if (run_pending_) {
        stop = now + kSliceNs;
      } else {
        wait_s = -1.0;
      }
    } else {
      stop = sim_pace_next(&pace_, now, &wait_s);
    }
    if (stop > now) {
      if (run_pending_ && run_target_ns_ < stop) {
        stop = run_target_ns_;
      }
      if (o_.limit_ns != 0U && o_.limit_ns < stop) {
        stop = o_.limit_ns;
      }
    }

    io_poll(stop > now ? 0.0 : wait_s);
    if (sim_signal != 0 || quit_) {
      return kExitOk;
    }
    if (stop <= now || (o_.mode == TimeMode::LOCKSTEP && !run_pending_)) {
      move_output();
      continue;  // io_poll may have started a run; recompute
    }
    host_->probe_peer(true);  // no output lost to a port opened just now
    twin_->probe_peer(true);
    const double t0 = wall_now();
    board_->run_until(stop);
    const double t1 = wall_now();
    busy_s_ += t1 - t0;
    if (o_.trace_wall) {  // what ran from `now` executed between t0 and t1 on the host's clock
      trace_.line(now, "wall %llu %llu %llu", static_cast<unsigned long long>(now),
                  static_cast<unsigned long long>(std::llround(t0 * 1e9)),
                  static_cast<unsigned long long>(std::llround(t1 * 1e9)));
    }
    busy_ns_ += board_->now_ns() - now;
    move_output();
  }
}

}  // namespace sim
}  // namespace tilde

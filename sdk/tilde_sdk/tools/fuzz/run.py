"""The run: run_fuzz and its steps, from reading the board to the verdict."""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

from ...errors import DeviceTimeoutError, TildeError
from ...link.device import Device
from ...protocol import Message
from ...protocol import messages as m
from .commands import ValidCommands, stats_once
from .generator import ItemQueue
from .ledger import ItemLedger
from .model import board_deltas, model_deltas
from .observe import Observer
from .pacing import Pacer, host_speed
from .report import FuzzReport
from .verdict import judge


@dataclass(frozen=True)
class _Settings:
    """run_fuzz's arguments, resolved (see run_fuzz)."""

    seconds: float
    seed: int
    rate_bytes_s: float
    burst_bytes: int
    baseline_s: float
    ping_every_s: float
    targets_every_s: float
    position_mode: bool | None
    wall_limit: float
    settle_s: float | None


def run_fuzz(
    device: Device,
    seconds: float = 10.0,
    seed: int = 0,
    *,
    rate_bytes_s: float = 8000.0,
    burst_bytes: int = 100,
    baseline_s: float = 1.0,
    ping_every_s: float = 0.1,
    targets_every_s: float = 0.02,
    position_mode: bool | None = None,
    max_wall_s: float | None = None,
    min_rate_ratio: float = 0.9,
    settle_s: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> FuzzReport:
    """Fuzzes `device`'s host port for `seconds` of board time; see the package doc."""
    t_wall0 = time.monotonic()
    opts = _Settings(
        seconds=seconds,
        seed=seed,
        rate_bytes_s=rate_bytes_s,
        burst_bytes=burst_bytes,
        baseline_s=baseline_s,
        ping_every_s=ping_every_s,
        targets_every_s=targets_every_s,
        position_mode=position_mode,
        wall_limit=max_wall_s if max_wall_s is not None else 3 * (seconds + baseline_s) + 20,
        settle_s=settle_s,
    )
    run = _Run(device, opts, progress or (lambda _s: None), t_wall0)
    run.session()
    run.account()
    run.report.wall_s = time.monotonic() - t_wall0
    judge(run.report, min_rate_ratio)
    return run.report


def _board_name(info: m.Info) -> str:
    try:
        kind_name = m.BoardKind(info.board_kind).name
    except ValueError:
        kind_name = f"board kind {info.board_kind}"
    return f"{kind_name} fw {info.fw_major}.{info.fw_minor}.{info.fw_patch}"


def _target_limits(device: Device) -> list[tuple[int, int]]:
    """Each joint's TARGET_MIN_UM..TARGET_MAX_UM, read from the board before the fuzz."""
    return [(device.get_param("TARGET_MIN_UM", j), device.get_param("TARGET_MAX_UM", j)) for j in range(m.N_JOINTS)]


class _Run:
    """One run's state, step by step: set up (the board, its limits, the items), then
    session() talks to the board, then account() works out the report."""

    def __init__(self, device: Device, opts: _Settings, say: Callable[[str], None], t_wall0: float) -> None:
        self.device, self.opts, self.say, self.t_wall0 = device, opts, say, t_wall0
        info = device.info or device.hello()
        is_delta = bool(info.capabilities & m.Capability.JOINT_STATE)
        self.stream: type[Message] = m.JointState if is_delta else m.Sliders
        board = _board_name(info)
        self.report = FuzzReport(board, device.port_name, opts.seed, 0.0, 0.0, self.stream.NAME)
        say(f"{board}: reading limits, generating items (seed {opts.seed})")
        limits = _target_limits(device) if is_delta else None
        self.report.limits = limits
        self.position = is_delta if opts.position_mode is None else (opts.position_mode and is_delta)
        # The TeleHand refreshes rx_lost once a second: its counters need longer to settle.
        self.settle_s = opts.settle_s if opts.settle_s is not None else (0.1 if is_delta else 1.1)
        # The items, generated before anything runs (about 40 bytes each; more on demand).
        self.queue = ItemQueue(int(opts.rate_bytes_s * opts.seconds / 40 * 1.3) + 50, opts.seed, limits)
        self.observer = Observer(self.report, self.stream, limits)
        self.clock = self.observer.clock
        self.commands = ValidCommands(
            device, self.report, limits if self.position else None, opts.ping_every_s, opts.targets_every_s
        )
        self.ledger = ItemLedger(self.report)
        self.tapped: list[bytes] = []  # every write to the port, in order: what the model is fed
        self.seq_restarts0 = 0
        self.s0: m.Stats | None = None  # the STATS brackets (write i0 and i1 in tapped)
        self.s1: m.Stats | None = None
        self.i0 = self.i1 = -1
        self.lost0 = 0

    def _wall_left(self) -> float:
        return self.opts.wall_limit - (time.monotonic() - self.t_wall0)

    def session(self) -> None:
        """Everything that talks to the board; the subscriptions, the tap and the mode are
        undone whatever happens."""
        unsubs = self.observer.subscribe(self.device)
        restore_idle = False
        self.seq_restarts0 = self.device.link.seq_restarts
        try:
            first = self.device.wait_for(self.stream, timeout=5.0)
            mode0 = getattr(first, "mode", int(m.Mode.IDLE))
            if self.position:
                self.device.set_mode(m.Mode.POSITION)
                restore_idle = mode0 == int(m.Mode.IDLE)
            unsubs.append(self.device.tap_tx(self.tapped.append))
            self._baseline()
            self._fuzz()
            self._close()
        finally:
            for u in unsubs:
                u()
            if restore_idle:
                with contextlib.suppress(TildeError):
                    self.device.set_mode(m.Mode.IDLE)

    def _commands_only(self, board_s: float, on_wall_limit: str | None) -> None:
        """Only the valid commands, for `board_s` board seconds or until the wall-clock limit
        (a failure, `on_wall_limit`, if given)."""
        t0 = self.clock.now()
        while self.clock.now() - t0 < board_s:
            if self._wall_left() <= 0:
                if on_wall_limit:
                    self.report.failures.append(on_wall_limit)
                break
            self.commands.due(self.clock.now())
            time.sleep(0.001)

    def _stats_bracket(self) -> m.Stats:
        return stats_once(self.device, timeout=max(2.0, self.device.timeout))

    def _baseline(self) -> None:
        # Terminate whatever the board's decoder may hold, then the stream's rate with only
        # the valid commands, then the first bracket.
        self.device.send_raw(b"\x00")
        self.observer.enter("baseline")
        self._commands_only(self.opts.baseline_s, "the board's clock did not advance during the baseline")
        self.i0 = len(self.tapped)  # the STATS_GET about to be written: one write, never retried
        self.s0 = self._stats_bracket()
        self.lost0 = self.device.link.lost
        self.observer.enter("fuzz")
        n = len(self.observer.frames["baseline"])
        self.say(f"baseline: {n} {self.stream.NAME} frames; fuzzing {self.opts.seconds:g} board s")

    def _fuzz(self) -> None:
        """The items, paced, between the valid commands, for `seconds` board seconds."""
        o = self.opts
        t0 = self.clock.now()
        sent = 0
        pending = b""  # the rest of the item being written
        speed = host_speed(self.observer.frames_of("baseline"))
        pacer = Pacer(o.rate_bytes_s, o.burst_bytes, speed, t0, time.monotonic())
        while True:
            now_b = self.clock.now()
            pacer.refill(now_b, time.monotonic())
            if now_b - t0 >= o.seconds and not pending:
                break
            if self._wall_left() <= 0:
                self.report.failures.append(
                    f"stopped by the wall-clock limit ({o.wall_limit:.0f} s) after {now_b - t0:.2f} board s"
                )
                break
            if not pending:
                self.commands.due(now_b)
                item = self.queue.pop()
                if not self.ledger.admit(item):
                    continue
                pending = item.data
            size = min(o.burst_bytes, len(pending))
            if not pacer.allows(size):
                time.sleep(0.0005)
                continue
            piece, pending = pending[:size], pending[size:]
            self.device.send_raw(piece)
            sent += size
            pacer.spend(size)
        self.report.seconds = self.clock.now() - t0
        self.say(f"fuzz done: {self.report.items} items; checking the counters")
        if pending:  # stopped early: finish the item, or the next frame would be glued to it
            self.device.send_raw(pending)
            sent += len(pending)
        self.report.fuzz_bytes = sent

    def _close(self) -> None:
        # Let the board's counters catch up, the valid commands going on; then the second
        # bracket, and a last PING: still answering after it all.
        self._commands_only(self.settle_s, None)
        self.observer.enter("after")
        self.i1 = len(self.tapped)
        try:
            self.s1 = self._stats_bracket()
        except DeviceTimeoutError:
            self.report.failures.append("no STATS after the fuzz: the board stopped answering")
        self.report.lost_during = self.device.link.lost - self.lost0
        self.commands.ping()

    def account(self) -> None:
        """The report's figures from what the session saw: the model against the board's
        counters, the stream's rates, the pings."""
        r, obs = self.report, self.observer
        expected = model_deltas(self.tapped, self.i0, self.i1)
        if self.s0 is None or self.s1 is None:
            pass
        elif expected is None:
            r.failures.append("the STATS brackets are missing from the sent bytes")
        else:
            r.expected, r.observed = expected, board_deltas(self.s0, self.s1)
            r.rx_lost = self.s1.rx_lost - self.s0.rx_lost
            r.tx_dropped = self.s1.tx_dropped - self.s0.tx_dropped
        r.exact = r.rx_lost == 0
        # Rates in board time (the host's clock alongside, for a simulator's speed).
        r.rate_before_hz, r.wall_rate_before_hz = obs.rate("baseline")
        r.rate_during_hz, r.wall_rate_during_hz = obs.rate("fuzz")
        r.frames_before = len(obs.frames["baseline"])
        r.frames_during = len(obs.frames["fuzz"])
        r.seq_restarts = self.device.link.seq_restarts - self.seq_restarts0
        r.bad_config_accepted = self.ledger.bad_configs_accepted(obs.config_values)
        r.nacks = obs.nacks
        r.faults = obs.faults
        r.outcomes_by_kind = self.ledger.outcomes_by_kind()
        if self.commands.rtts:
            r.ping_p50_ms = statistics.median(self.commands.rtts) * 1e3
            r.ping_max_ms = max(self.commands.rtts) * 1e3

"""The closed loop on the SDK: observe, infer asynchronously, send the chunk at the control rate.

Time runs on a grid of policy steps (step_s = downsample / the buffer's rate), as in the
training windows. At every step the newest observation joins the history. A chunk is asked
for `lead` steps before the current one's n_action_steps window ends, from the history then,
and takes over when it arrives; in between, the current chunk keeps the hand moving (its
horizon outlasts the window), so the hand never waits for the model. Targets are the chunk
interpolated at the send time, clipped to the board's limits. A stale joint state or camera
frame, an inference error, a stall longer than max_stall_s or a disconnect stops the run,
and every stop leaves the hand in POSITION mode holding its measured pose.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.runner.chunk import ActionChunk
from tilde_policy.runner.inference import InferenceWorker
from tilde_policy.runner.loaded import LoadedPolicy
from tilde_policy.runner.observation import LatestFrames, Observation, Stale, take_observation
from tilde_policy.runner.stats import RunStats, percentile_ms
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.errors import TildeError

OnSend = Callable[[npt.NDArray[np.float64], float], None]  # (targets mm after clipping, host time)


@dataclass(frozen=True)
class RunResult:
    stop_reason: (
        str  # duration | stopped | stale_state | stale_camera | stalled | inference_error | bad_action | disconnected
    )
    detail: str
    stats: RunStats
    held: bool  # the hand was left holding its measured pose

    @property
    def ok(self) -> bool:
        return self.stop_reason in ("duration", "stopped")


class _Stop(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


class PolicyRunner:
    def __init__(
        self,
        lp: LoadedPolicy,
        hand: DeltaHand,
        cameras: Mapping[str, LatestFrames] | None = None,
        config: RunnerConfig | None = None,
        *,
        on_send: OnSend | None = None,
    ) -> None:
        cams = dict(cameras or {})
        missing = [c for c in lp.cameras if c not in cams]
        if missing:
            raise ValueError(f"the policy needs cameras {list(lp.cameras)}; missing {missing} (given {sorted(cams)})")
        self.lp, self.hand, self.config = lp, hand, config or RunnerConfig()
        self.cameras = {c: cams[c] for c in lp.cameras}
        self.on_send = on_send
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._result: RunResult | None = None
        self._log: IO[str] | None = None

    # ---- public ---------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def run(self, duration_s: float | None = None) -> RunResult:
        """Runs until `duration_s` has passed, stop() is called, or something stops it."""
        self._stop.clear()
        self._result = self._run(duration_s)
        return self._result

    def start(self, duration_s: float | None = None) -> None:
        """run() on a background thread; stop() ends it and returns the result."""
        if self.running:
            raise RuntimeError("the runner is already running")
        self._stop.clear()
        self._result = None

        def body() -> None:
            self._result = self._run(duration_s)

        self._thread = threading.Thread(target=body, name="policy-runner", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> RunResult:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise TimeoutError("the runner did not stop")
            self._thread = None
        if self._result is None:
            raise RuntimeError("the runner has not run")
        return self._result

    def wait(self, timeout: float | None = None) -> RunResult | None:
        """The result once a start()ed run ends by itself (None on timeout)."""
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                return None
        return self._result

    # ---- the loop -------------------------------------------------------------------
    def _run(self, duration_s: float | None) -> RunResult:
        cfg, lp = self.config, self.lp
        pcfg = lp.policy.config
        period, step = 1.0 / cfg.control_hz, lp.step_s
        limits = self.hand.limits()
        lo, hi = np.asarray(limits.min_mm), np.asarray(limits.max_mm)
        self._log = open(cfg.log_path, "a", encoding="utf-8") if cfg.log_path else None  # noqa: SIM115
        worker = InferenceWorker(lp, cfg.device, cfg.seed, cfg.num_inference_steps, cfg.cpu_threads)
        latencies: list[float] = []
        counters = {"late": 0, "stalls": 0, "sends": 0, "clipped": 0}
        self._first_send = math.nan
        stall_s, stall_since = 0.0, math.nan
        ages = {"state": 0.0, "frame": 0.0}
        lead = cfg.lead_steps if cfg.lead_steps is not None else 1
        first_latency = math.nan
        t_start = time.monotonic()
        reason, detail = "stopped", ""
        try:
            first = self._observe(ages)
            history: deque[Observation] = deque([first] * pcfg.n_obs_steps, maxlen=pcfg.n_obs_steps)
            worker.submit(0, history)
            chunk = self._first_chunk(worker)
            first_latency = chunk.latency_s
            latencies.append(chunk.latency_s)
            self._event("chunk", index=0, latency_ms=chunk.latency_s * 1e3, first=True)
            grid0, g = first.host_time, 0
            lead = self._lead(latencies, step, pcfg.n_action_steps)
            next_request: float = pcfg.n_action_steps - lead
            next_tick = time.monotonic()
            while True:
                now = time.monotonic()
                if self._stop.is_set():
                    reason = "stopped"
                    break
                if duration_s is not None and now - t_start >= duration_s:
                    reason = "duration"
                    break
                obs = self._observe(ages, now)
                due = int((now - grid0) / step)
                if due > g:
                    g = due
                    history.append(obs)
                if g >= next_request and worker.submit(g, history):
                    self._event("request", index=g, lead_steps=lead)
                    next_request = math.inf  # until the chunk comes back
                new = worker.poll()
                if new is not None:
                    window_end = chunk.t0 + pcfg.n_action_steps * step
                    late = now > window_end
                    counters["late"] += late
                    latencies.append(new.latency_s)
                    self._event("chunk", index=new.index, latency_ms=new.latency_s * 1e3, late=late)
                    chunk = new
                    if cfg.lead_steps is None:
                        lead = self._lead(latencies, step, pcfg.n_action_steps)
                    next_request = chunk.index + max(1, pcfg.n_action_steps - lead)
                if now > chunk.end_time:  # nothing planned any more: hold the last action
                    if math.isnan(stall_since):
                        stall_since = now
                        counters["stalls"] += 1
                        self._event("stall", index=g)
                    if now - stall_since > cfg.max_stall_s:
                        raise _Stop(
                            "stalled", f"no new chunk for {now - stall_since:.2f} s (max_stall_s {cfg.max_stall_s})"
                        )
                elif not math.isnan(stall_since):
                    stall_s += now - stall_since
                    stall_since = math.nan
                self._send(chunk.at(now), lo, hi, now, counters)
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_tick = time.monotonic()  # behind: do not burst to catch up
        except _Stop as stop:
            reason, detail = stop.reason, stop.detail
        except TildeError as exc:
            reason, detail = "disconnected", f"{type(exc).__name__}: {exc}"
        except KeyboardInterrupt:  # Ctrl-C: still leave the hand holding
            reason, detail = "stopped", "interrupted"
        finally:
            if not math.isnan(stall_since):
                stall_s += time.monotonic() - stall_since
            worker.close()
        held = self._hold()
        elapsed = time.monotonic() - t_start
        stats = RunStats(
            duration_s=elapsed,
            chunks=len(latencies),
            latency_ms_p50=percentile_ms(latencies, 50),
            latency_ms_p95=percentile_ms(latencies, 95),
            latency_ms_max=percentile_ms(latencies, 100),
            first_latency_ms=first_latency * 1e3,
            late_chunks=counters["late"],
            stalls=counters["stalls"],
            stall_s=stall_s,
            sends=counters["sends"],
            send_hz=self._send_hz(counters["sends"]),
            clipped_sends=counters["clipped"],
            lead_steps=lead,
            max_state_age_ms=ages["state"] * 1e3,
            max_frame_age_ms=ages["frame"] * 1e3,
        )
        self._event("stop", reason=reason, detail=detail, held=held, stats=stats.to_dict())
        if self._log is not None:
            self._log.close()
            self._log = None
        return RunResult(reason, detail, stats, held)

    def _observe(self, ages: dict[str, float], now: float | None = None) -> Observation:
        got = take_observation(self.hand, self.cameras, self.config.max_state_age_s, self.config.max_frame_age_s, now)
        if isinstance(got, Stale):
            raise _Stop(got.reason, got.detail)
        ages["state"] = max(ages["state"], got.state_age_s)
        ages["frame"] = max([ages["frame"], *got.frame_ages_s.values()])
        return got

    def _first_chunk(self, worker: InferenceWorker) -> ActionChunk:
        deadline = time.monotonic() + self.config.first_chunk_timeout_s
        while time.monotonic() < deadline:
            if self._stop.is_set():
                raise _Stop("stopped", "before the first chunk")
            try:
                chunk = worker.poll(timeout=0.05)
            except Exception as exc:
                raise _Stop("inference_error", f"{type(exc).__name__}: {exc}") from exc
            if chunk is not None:
                return self._checked(chunk)
            self._observe({"state": 0.0, "frame": 0.0})  # the hand holds still, but stays watched
        raise _Stop("stalled", f"no first chunk within {self.config.first_chunk_timeout_s} s")

    def _checked(self, chunk: ActionChunk) -> ActionChunk:
        if not np.all(np.isfinite(chunk.actions_mm)):
            raise _Stop("bad_action", f"chunk {chunk.index} has non-finite actions")
        return chunk

    @staticmethod
    def _lead(latencies: list[float], step: float, n_action_steps: int) -> int:
        """Steps of head start for the next request: the recent worst latency, with 20 % margin."""
        worst = max(latencies[-5:]) * 1.2
        return int(min(max(1, math.ceil(worst / step)), max(1, n_action_steps - 1)))

    def _send(
        self,
        target: npt.NDArray[np.float64],
        lo: npt.NDArray[np.float64],
        hi: npt.NDArray[np.float64],
        now: float,
        counters: dict[str, int],
    ) -> None:
        if not np.all(np.isfinite(target)):
            raise _Stop("bad_action", "non-finite target")
        clipped = np.clip(target, lo, hi)
        counters["clipped"] += bool(np.any(clipped != target))
        self.hand.set_targets(clipped)
        counters["sends"] += 1
        if math.isnan(self._first_send):
            self._first_send = now
        if self.on_send is not None:
            self.on_send(clipped, now)

    def _send_hz(self, sends: int) -> float:
        """Over the sending time: the first (synchronous) inference is not a gap in the rate."""
        span = time.monotonic() - self._first_send
        return (sends - 1) / span if sends > 1 and span > 0 else 0.0

    def _hold(self) -> bool:
        """POSITION mode at the measured pose; False if the board could not be told."""
        try:
            self.hand.position_mode(hold=True)
            return True
        except (TildeError, TimeoutError, OSError) as exc:
            self._event("hold_failed", error=f"{type(exc).__name__}: {exc}")
            return False

    def _event(self, event: str, **fields: Any) -> None:
        if self._log is not None:
            self._log.write(json.dumps({"event": event, "t": time.monotonic(), **fields}) + "\n")
            self._log.flush()


def open_log(path: str | Path) -> list[dict[str, Any]]:
    """The runner's JSON-lines log, parsed."""
    return [json.loads(line) for line in Path(path).read_text(encoding="utf-8").splitlines() if line.strip()]

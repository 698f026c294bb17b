"""DAgger on the rig: the policy drives the DeltaHand; a trigger (key or TeleHand gesture)
pauses it, the person matches the TeleHand to the hand's held pose, takes over, and the
correction is recorded as an episode tagged "dagger"; giving back resumes the policy.

    session = DaggerSession(load_policy("runs/dp"), hand, tele, DaggerConfig(Path("corrections")),
                            cameras=[cam], trigger=KeyTrigger(TerminalKeys()))
    result = session.run()          # until STOP, the time limit, a disconnect or an error
    build_corrections(result.root, Path("corrections.zarr"), like="demos.zarr")
    # tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft

Phases, each ended by the trigger (see triggers.py for which key does what):

1. policy: a fresh PolicyRunner per segment. TAKE_OVER stops it; the runner leaves the
   hand in POSITION mode holding its measured pose, so nothing moves while the person
   gets ready, and no SET_TARGETS come from the policy until it resumes. A runner that
   stops by itself (stale state or frame, a stall, a bad chunk) leaves the hand holding
   too; the session then waits for TAKE_OVER (correct from there) or STOP. A disconnect
   ends the session.
2. handover: tilde_sdk.twin.Handover waits until every TeleHand joint is within
   `threshold_mm` of the hand for `hold_s` (on_status gets the per-joint mismatch at
   20 Hz), then engages: a short ramp into direct (twin cable) or relayed following.
   A timeout, or DISCARD, resumes the policy without a correction.
3. correction: an EpisodeRecorder records JOINT_STATE, SLIDERS, the cameras and, when
   relayed, the forwarded targets as host actions, into `root` (a recording folder, so
   `tilde dataset build` reads it too), tagged `tags`. GIVE_BACK saves it, stops the twin
   (the hand holds its pose in POSITION mode) and resumes the policy; DISCARD throws it
   into `discarded/`; STOP saves it and ends the session.

The correction's meta.json gets a "dagger" entry: the checkpoint, the mode, when the
pause, the match and the engage happened, and what ended it.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from tilde_policy.config.configuration_dagger import DaggerConfig
from tilde_policy.config.configuration_runner import RunnerConfig
from tilde_policy.dagger.correction import correction_settings, file_correction
from tilde_policy.dagger.results import Correction, DaggerResult, DaggerStatus, Event, PolicySegment, StatusPhase
from tilde_policy.dagger.triggers import DaggerEvent, Phase, Trigger
from tilde_policy.runner import LoadedPolicy, PolicyRunner
from tilde_sdk.clients.deltahand import DeltaHand
from tilde_sdk.clients.telehand import TeleHand
from tilde_sdk.errors import DisconnectedError, TildeError
from tilde_sdk.recorder import EpisodeRecorder, EpisodeSettings, EpisodeSources
from tilde_sdk.recorder.episode_format import episode_name
from tilde_sdk.recorder.metadata import board_meta, manifest
from tilde_sdk.recorder.session import DisconnectWatch, open_root
from tilde_sdk.recorder.sources import FrameLike
from tilde_sdk.twin import (
    Engaged,
    EngageRefused,
    EngageTimeout,
    Forwarded,
    Handover,
    HandoverTimeout,
    HandoverUpdate,
    Relay,
)


class DaggerCamera(Protocol):
    """A camera both the runner (latest()) and the recorder (subscribe()) can use;
    tilde_sdk.camera.Camera is one."""

    @property
    def name(self) -> str: ...

    @property
    def target_fps(self) -> float: ...

    def latest(self) -> FrameLike | None: ...

    def subscribe(self, callback: Callable[[FrameLike], None]) -> Callable[[], None]: ...


class _Cancelled(Exception):
    def __init__(self, event: DaggerEvent | None, why: str) -> None:
        super().__init__(why)
        self.event, self.why = event, why


class _SendLog:
    """The runner's sends (on its control thread): a count and the first and last times."""

    def __init__(self) -> None:
        self.count = 0
        self.first = self.last = float("nan")

    def __call__(self, _targets: npt.NDArray[np.float64], t: float) -> None:
        if self.count == 0:
            self.first = t
        self.count += 1
        self.last = t


class DaggerSession:
    def __init__(
        self,
        policy: LoadedPolicy,
        hand: DeltaHand,
        tele: TeleHand,
        config: DaggerConfig,
        *,
        trigger: Trigger,
        cameras: Sequence[DaggerCamera] = (),
        runner_config: RunnerConfig | None = None,
        on_status: Callable[[DaggerStatus], None] | None = None,
    ) -> None:
        names = [c.name for c in cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        missing = [c for c in policy.cameras if c not in names]
        if missing:
            raise ValueError(f"the policy needs cameras {list(policy.cameras)}; missing {missing}")
        self.policy = policy
        self.hand = hand
        self.tele = tele
        self.config = config
        self.trigger = trigger
        self.cameras = tuple(cameras)
        self.runner_config = runner_config or RunnerConfig()
        self.on_status = on_status
        self.result = DaggerResult(config.root)
        self.next_index = 0
        self._rec: EpisodeRecorder | None = None  # the correction recording, for the relay's actions
        self._watch = DisconnectWatch({"deltahand": self.hand, "telehand": self.tele})
        self._last_status = 0.0
        self._t0 = 0.0

    # ---- public ------------------------------------------------------------------------
    def run(self) -> DaggerResult:
        """Policy, corrections, policy... until STOP, the time limit, a disconnect or an error."""
        self._prepare()
        hooks = self._watch.attach()
        self._t0 = time.monotonic()
        try:
            self.hand.position_mode(hold=True)  # the runner's targets act only in POSITION mode
            while True:
                event = self._policy_phase()
                if event is not DaggerEvent.TAKE_OVER:
                    break
                if self._correction_phase() == "stop":
                    break
                self._emit("resumed", "policy", 0.0, "the policy resumes")
        except TildeError as exc:
            self.result.stopped_by = "disconnected" if isinstance(exc, DisconnectedError) else "error"
            self.result.error = f"{type(exc).__name__}: {exc}"
        except BaseException:
            self.result.stopped_by = "interrupted"
            raise
        finally:
            for unhook in hooks:
                unhook()
            self._hold()
        self._emit("stopped", "done", time.monotonic() - self._t0, self.result.summary())
        return self.result

    # ---- set-up ------------------------------------------------------------------------
    def _prepare(self) -> None:
        cfg = self.config
        boards = {"deltahand": board_meta(self.hand), "telehand": board_meta(self.tele)}
        wanted = manifest(cfg.task, boards, [c.name for c in self.cameras]) | {"tags": list(cfg.tags)}
        # DAgger rounds add to the same corrections folder.
        self.next_index = open_root(cfg.root, wanted, resume=True, what="add corrections to")

    def _settings(self) -> EpisodeSettings:
        """Asked after engage: relaying changes the TeleHand's stream rate."""
        fps = {c.name: c.target_fps for c in self.cameras}
        return correction_settings(self.config, self.policy.source, self.hand, self.tele, fps)

    # ---- phases ------------------------------------------------------------------------
    def _policy_phase(self) -> DaggerEvent | None:
        """Runs the policy until the trigger, the time limit or the runner itself ends it."""
        cfg = self.config
        sends = _SendLog()
        cams = {c.name: c for c in self.cameras}
        runner = PolicyRunner(self.policy, self.hand, cams, self.runner_config, on_send=sends)
        started = time.monotonic()
        runner.start()
        self._emit("policy", "policy", 0.0, f"policy running ({self.policy.source or 'in memory'})")
        event: DaggerEvent | None = None
        ended_by = "interrupted"
        try:
            while True:
                now = time.monotonic()
                if cfg.duration_s is not None and now - self._t0 >= cfg.duration_s:
                    ended_by = self.result.stopped_by = "time limit"
                    break
                event = self.trigger.poll("policy")
                if event is DaggerEvent.TAKE_OVER:
                    ended_by = "take over"
                    break
                if event is DaggerEvent.STOP:
                    ended_by = self.result.stopped_by = "stop"
                    break
                event = None
                if not runner.running:
                    ended_by = "runner"
                    break
                gone = self._watch.reason()
                if gone:
                    ended_by = self.result.stopped_by = "disconnected"
                    self.result.error = gone
                    break
                self._tick("policy", now - started)
                time.sleep(cfg.poll_interval_s)
        finally:
            # Stops sending; the runner leaves the hand in POSITION mode at its measured pose.
            res = runner.stop()
            self.result.segments.append(
                PolicySegment(started, time.monotonic(), res, sends.count, sends.first, sends.last, ended_by)
            )
        if ended_by == "runner":
            why = f"the runner stopped: {res.stop_reason}" + (f" ({res.detail})" if res.detail else "")
            self.result.runner_stops.append(why)
            if res.stop_reason == "disconnected" or self._watch.reason():
                self.result.stopped_by, self.result.error = "disconnected", why
                return None
            # A stale stream, a stall or a bad chunk: the hand holds, and the person decides.
            self._emit("warning", "policy", 0.0, why + "; the hand holds: take over, or quit")
            event = self._wait_for_person()
        if event is DaggerEvent.TAKE_OVER:
            self._emit("paused", "handover", 0.0, "policy paused; match the TeleHand to the hand")
        return event

    def _wait_for_person(self) -> DaggerEvent | None:
        """After the runner stopped by itself: TAKE_OVER, or None once the session ends."""
        cfg = self.config
        since = time.monotonic()
        while True:
            now = time.monotonic()
            if cfg.duration_s is not None and now - self._t0 >= cfg.duration_s:
                self.result.stopped_by = "time limit"
                return None
            event = self.trigger.poll("policy")
            if event is DaggerEvent.TAKE_OVER:
                return event
            if event is DaggerEvent.STOP:
                return None
            gone = self._watch.reason()
            if gone:
                self.result.stopped_by, self.result.error = "disconnected", gone
                return None
            self._tick("policy", now - since)
            time.sleep(cfg.poll_interval_s)

    def _correction_phase(self) -> Literal["resume", "stop"]:
        paused_at = time.monotonic()
        got = self._handover(paused_at)
        if not isinstance(got, tuple):
            self.result.cancelled.append(got.why)
            self._emit("cancelled", "handover", time.monotonic() - paused_at, got.why)
            return "stop" if got.event is DaggerEvent.STOP else "resume"
        engaged, matched_at = got
        engaged_at = time.monotonic()
        self._emit("engaged", "correction", 0.0, f"the person drives ({engaged.mode}); give back when done")
        return self._record_correction(engaged, paused_at, matched_at, engaged_at)

    def _handover(self, paused_at: float) -> tuple[Engaged, float] | _Cancelled:
        cfg = self.config
        ho = Handover(self.tele, self.hand, cfg.mode, cfg.threshold_mm, cfg.hold_s)
        if isinstance(ho.follower, Relay):
            ho.follower.on_forward = self._log_forward  # relayed targets are the correction's actions
        deadline = paused_at + cfg.handover_timeout_s

        def on_update(u: HandoverUpdate) -> None:
            event = self.trigger.poll("handover")
            if event in (DaggerEvent.DISCARD, DaggerEvent.STOP):
                raise _Cancelled(event, f"handover cancelled ({event.value})")
            gone = self._watch.reason()
            if gone:
                raise DisconnectedError(gone)
            self._emit("handover", "handover", u.elapsed_s, "", handover=u)

        why = "no match"
        try:
            for _ in range(cfg.engage_tries):
                try:
                    ho.wait(max(0.0, deadline - time.monotonic()), on_update=on_update)
                except HandoverTimeout as exc:
                    why = f"handover timed out after {cfg.handover_timeout_s:g} s: {exc}"
                    break
                except _Cancelled as c:
                    self._twin_off()
                    return c
                matched_at = time.monotonic()
                try:
                    return ho.engage(), matched_at
                except (EngageRefused, EngageTimeout) as exc:  # moved after the match: match again
                    why = f"engage failed: {exc}"
                    self._emit("warning", "handover", time.monotonic() - paused_at, why + "; match again")
            else:
                why = f"no engage after {cfg.engage_tries} matches ({why})"
        except BaseException:
            self._twin_off()
            raise
        self._twin_off()
        return _Cancelled(None, why)

    def _record_correction(
        self, engaged: Engaged, paused_at: float, matched_at: float, engaged_at: float
    ) -> Literal["resume", "stop"]:
        cfg = self.config
        index = self.next_index
        folder = cfg.root / episode_name(index)
        sources = EpisodeSources(self.hand, self.tele, self.cameras)
        rec = EpisodeRecorder(folder, index, sources, self._settings())
        started_at = ended_at = time.monotonic()
        outcome: Literal["resume", "stop"] = "resume"
        keep, complete, reason = True, False, "interrupted"
        try:
            rec.start()
            self._rec = rec
            started_at = time.monotonic()
            while True:
                event = self.trigger.poll("correction")
                if event is not None and event is not DaggerEvent.TAKE_OVER:
                    name = getattr(self.trigger, "last", None) or self.trigger.name
                    reason = f"{event.value} ({name})"
                    keep, complete = event is not DaggerEvent.DISCARD, True
                    outcome = "stop" if event is DaggerEvent.STOP else "resume"
                    break
                if cfg.max_correction_s is not None and rec.elapsed() >= cfg.max_correction_s:
                    reason, complete = f"max_correction_s {cfg.max_correction_s:g}", True
                    break
                gone = self._watch.reason() or (
                    f"writer error: {rec.writer.error}" if rec.writer.error is not None else None
                )
                if gone:
                    reason, outcome = gone, "stop"
                    self.result.stopped_by = "disconnected" if self._watch.gone else "error"
                    self.result.error = gone
                    break
                self._tick("correction", rec.elapsed(), rec.samples())
                time.sleep(cfg.poll_interval_s)
        finally:
            # The recording ends before the twin does: nothing after the give-back is in it.
            self._rec = None
            meta = rec.stop(complete=complete, end_reason=reason) if rec.recording else rec.meta
            ended_at = time.monotonic()
            try:
                engaged.stop()  # direct: POSITION holding, twin off; relay: forwarding off, settings back
            finally:
                self._hold()
        released_at = time.monotonic()
        rep = engaged.report
        rates = rec.rates
        made = Correction(
            path=folder,
            index=index,
            kept=keep,
            complete=bool(meta.get("complete", False)),
            end_reason=reason,
            paused_at=paused_at,
            matched_at=matched_at,
            engaged_at=engaged_at,
            started_at=started_at,
            ended_at=ended_at,
            released_at=released_at,
            engage_ramp_s=rep.ramp_s,
            engage_initial_mm=rep.initial.max_abs_mm,
            samples=rec.samples(),
            rate_ok=rates.ok if rates is not None else None,
        )
        segment = len(self.result.segments) - 1
        correction = file_correction(made, meta, cfg, self.policy.source, engaged.mode, segment)
        if keep:
            self.next_index = index + 1
        self.result.corrections.append(correction)
        if rates is not None:
            for warning in rates.warnings:
                self._emit("warning", "correction", ended_at - started_at, warning)
        what: Event = "saved" if keep else "discarded"
        path = correction.path
        self._emit(what, "correction", ended_at - started_at, f"correction {index} {what}: {path} ({reason})")
        return outcome

    # ---- helpers -----------------------------------------------------------------------
    def _log_forward(self, f: Forwarded) -> None:
        rec = self._rec
        if rec is not None:
            rec.log_action(f.targets_um, f.host_time)

    def _twin_off(self) -> None:
        """A handover that did not engage leaves the TeleHand's twin forwarding (switched on
        by the direct link check) off again, as the session found it."""
        if self.config.mode == "direct":
            with contextlib.suppress(TildeError):
                self.tele.set_twin(False)

    def _hold(self) -> None:
        """POSITION mode at the measured pose, so the hand never keeps following or drifting."""
        with contextlib.suppress(TildeError, TimeoutError, OSError):
            self.hand.position_mode(hold=True)

    def _tick(self, phase: Phase, elapsed: float, samples: Mapping[str, int] | None = None) -> None:
        now = time.monotonic()
        if now - self._last_status >= self.config.status_interval_s:
            self._last_status = now
            self._emit("tick", phase, elapsed, "", samples=samples or {})

    def _emit(
        self,
        event: Event,
        phase: StatusPhase,
        elapsed: float,
        message: str,
        *,
        handover: HandoverUpdate | None = None,
        samples: Mapping[str, int] | None = None,
    ) -> None:
        if self.on_status is None:
            return
        saved = sum(c.kept for c in self.result.corrections)
        self.on_status(DaggerStatus(event, phase, elapsed, saved, handover, dict(samples or {}), message))

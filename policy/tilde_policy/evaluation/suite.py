"""The evaluation suite (`make eval`): the paper's studies in the simulated world, each a table in
docs/results.md with the command that produced it.

Demonstrations and rollouts run without boards (direct.py: the same world, expert, dataset layout
and policy code, simulated time), so a study trains and scores many policies in minutes per policy
rather than hours. Each study writes its figures to build/eval/<study>.json and its table into
docs/results.md between `<!-- study:NAME -->` markers; tables of studies not run are left as they are.
Each trained arm leaves its score and key (arm_key: arm, data, seeds, configs and a digest of the code)
in its run folder, so a study cut off and run again, or run with more seeds, trains only what is new
(`--fresh` trains everything again).

    python -m tilde_policy.evaluation ablation --task cap_twist   # DP / BC / IBC x state / state+camera
    python -m tilde_policy.evaluation efficiency --task shape_insert  # success against the number of demos
    python -m tilde_policy.evaluation robustness          # perturbed start pose, held-out objects
    python -m tilde_policy.evaluation dagger              # before and after one round of corrections
    python -m tilde_policy.evaluation seeds --task shape_insert_one_mode --frames 96 128 --crop 64 96 \
        --seeds 3 --exec 12 8                             # DP + camera over training seeds, two horizons

`--task` picks the world task (the world's registry, tilde_sdk.world.tasks.registry: block_slide, the
default, cap_twist, shape_insert, and the one-mode experts' variants); `--recipe` the configuration
measured best for it (config/configuration_recipes.py); `--frames`, `--crop` and `--set` change the configuration.
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

import tilde_policy
import tilde_sdk
from tilde_policy.config.configuration_pipeline import DemoConfig
from tilde_policy.config.configuration_recipes import Recipe
from tilde_policy.evaluation.direct import CAMERA, DirectConfig, Rollout, record_direct, rollout
from tilde_policy.pipeline.train import train_policy
from tilde_policy.runner import load_policy, set_action_steps
from tilde_policy.train_jobs import finetune
from tilde_sdk.dataset import ReplayBuffer, write_replay_buffer
from tilde_sdk.paths import REPO_ROOT
from tilde_sdk.world import ObjectSpec, World
from tilde_sdk.world.tasks.registry import TaskSpec, task_spec

F64 = npt.NDArray[np.float64]
EVAL_SEED = 100_000  # evaluation resets, never among the demonstrations' seeds (0, 1, ...)
RESULTS_MD = REPO_ROOT / "docs" / "results.md"
OUT = REPO_ROOT / "build" / "eval"


@dataclass(frozen=True)
class SuiteConfig:
    task: str = "block_slide"  # tilde_sdk.world.tasks.registry.TASK_SPECS
    n_demos: int = 40
    n_eval: int = 20
    eval_time_s: float | None = None  # None: the task's
    train: DemoConfig = field(default_factory=DemoConfig)
    direct: DirectConfig = field(default_factory=DirectConfig)
    out: Path = OUT
    results: Path = RESULTS_MD  # the markdown the tables go into
    reuse: bool = True  # an arm already trained and scored with the same key (arm_key) is not run again

    def __post_init__(self) -> None:
        task_spec(self.task)  # a precise error for an unknown task, before anything runs
        if self.n_demos < 1 or self.n_eval < 1:
            raise ValueError(f"SuiteConfig: n_demos and n_eval must be >= 1, got {self.n_demos}, {self.n_eval}")

    @property
    def spec(self) -> TaskSpec:
        return task_spec(self.task)

    @property
    def eval_s(self) -> float:
        return self.eval_time_s if self.eval_time_s is not None else self.spec.eval_time_s

    @property
    def task_out(self) -> Path:
        return self.out / self.task


def with_recipe(cfg: SuiteConfig, recipe: Recipe) -> SuiteConfig:
    """`cfg` with the recipe's task, stored frames, crop and scene reader (the suite keeps the task's
    episode lengths)."""
    direct = replace(cfg.direct, image_size=recipe.frames)
    return replace(cfg, task=recipe.task, direct=direct, train=recipe.training(cfg.train))


@dataclass(frozen=True)
class Arm:
    """One policy to train and score."""

    policy: str  # dp | bc | ibc
    camera: bool = True

    @property
    def name(self) -> str:
        return f"{self.policy.upper()} {'state+camera' if self.camera else 'state only'}"


@dataclass
class Score:
    arm: str
    n_demos: int
    seed: int
    successes: int
    episodes: int
    mean_error: float  # the task's error figure (TaskSpec.error_key), mean over episodes
    train_s: float
    condition: str = ""
    task: str = "block_slide"
    # Each episode's end: the task's info() and success, in evaluation order (which check failed where).
    per_episode: list[dict[str, float]] = field(default_factory=list)

    @property
    def rate(self) -> float:
        return self.successes / max(1, self.episodes)


def demos(cfg: SuiteConfig, n: int, seed: int = 0, log: Callable[[str], None] = print) -> Path:
    """The task's demonstrations by its multimodal expert (n episodes from `seed`), recorded once and
    reused while the key beside them (_demos_key) matches: other code or another recording config
    records them again, so an expert changed since leaves no stale set behind."""
    spec = cfg.spec
    h, w = cfg.direct.image_size
    path = cfg.out / "data" / f"{spec.name}_n{n}_s{seed}_{h}x{w}.zarr"

    def record() -> None:
        t = time.perf_counter()
        direct = replace(cfg.direct, episode_time_s=spec.episode_time_s)
        d = record_direct(World(spec.demonstration_task()), spec.expert(), n, seed * 1000, path, spec.rest(), direct)
        log(f"  demos: {d.kept}/{n} kept (expert success), {d.steps} steps, {time.perf_counter() - t:.0f} s -> {path}")

    _written_once(path, _demos_key(cfg, n, seed), record)
    return path


def _demos_key(cfg: SuiteConfig, n: int, seed: int) -> dict[str, Any]:
    direct = replace(cfg.direct, episode_time_s=cfg.spec.episode_time_s)
    return _as_read_back({"task": cfg.spec.name, "n": n, "seed": seed, "direct": asdict(direct), "code": code_digest()})


def _written_once(data: Path, key: dict[str, Any], write: Callable[[], None]) -> None:
    """Run `write` unless `data` is there with `key` beside it (data without a key is not trusted).
    The key is written last, so a write cut off part way is never taken for done."""
    f = data.with_name(data.name + ".key.json")
    if data.is_dir() and f.is_file() and json.loads(f.read_text()) == key:
        return
    f.unlink(missing_ok=True)
    write()
    f.write_text(json.dumps(key, indent=1))


def score(
    ckpt: Path,
    cfg: SuiteConfig,
    obj: ObjectSpec | None = None,
    perturb_mm: float = 0.0,
    action_steps: int | None = None,
) -> list[Rollout]:
    """`cfg.n_eval` closed-loop episodes on resets never in the demonstrations (`obj`: a held-out one;
    `action_steps`: steps executed per chunk, None as trained)."""
    lp = set_action_steps(load_policy(ckpt), action_steps)
    world, rest = World(cfg.spec.task(obj)), cfg.spec.rest()
    return [
        rollout(lp, world, EVAL_SEED + k, rest, cfg.eval_s, cfg.direct, perturb_mm=perturb_mm, generator_seed=k)
        for k in range(cfg.n_eval)
    ]


def _score(
    cfg: SuiteConfig, arm: str, n_demos: int, seed: int, rolls: Sequence[Rollout], train_s: float, condition: str = ""
) -> Score:
    err = float(np.mean([cfg.spec.error(r.info) for r in rolls]))
    ends = [{"seed": float(r.seed), "success": float(r.success), **r.info} for r in rolls]
    return Score(arm, n_demos, seed, sum(r.success for r in rolls), len(rolls), err, train_s, condition, cfg.task, ends)


@functools.cache  # the code this process imported: read once, not once per arm
def code_digest() -> str:
    """sha256 of the policy and SDK packages' sources: a trained arm is reused only by the same code."""
    h = hashlib.sha256()
    for pkg in (tilde_policy, tilde_sdk):
        root = Path(pkg.__path__[0])
        for f in sorted(root.rglob("*.py")):
            h.update(f"{pkg.__name__}/{f.relative_to(root).as_posix()}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def arm_key(arm: Arm, data: Path, n_demos: int, cfg: SuiteConfig, seed: int) -> dict[str, Any]:
    """Everything an arm's score depends on, as JSON: two runs with equal keys train the same policy on
    the same demonstrations and score it on the same resets."""
    key = {
        "arm": asdict(arm),
        "task": cfg.task,
        "data": str(data.resolve()),
        "n_demos": n_demos,
        "seed": seed,
        "n_eval": cfg.n_eval,
        "eval_s": cfg.eval_s,
        "train": asdict(cfg.train),
        "direct": asdict(cfg.direct),
        "code": code_digest(),
    }
    return _as_read_back(key)


def _as_read_back(key: dict[str, Any]) -> dict[str, Any]:
    """`key` as it reads back from its JSON file (tuples as lists, paths as strings), to compare."""
    loaded: dict[str, Any] = json.loads(json.dumps(key, default=str))
    return loaded


SCORE_FILE = "score.json"


def _reused(out: Path, key: dict[str, Any], name: str = SCORE_FILE) -> tuple[Path, Score] | None:
    f = out / name
    if not f.exists():
        return None
    saved = json.loads(f.read_text())
    ckpt = Path(saved.get("checkpoint", ""))
    if saved.get("key") != key or not ckpt.is_dir():
        return None
    return ckpt, Score(**saved["score"])


def train_and_score(
    arm: Arm, data: Path, n_demos: int, cfg: SuiteConfig, seed: int, out: Path, log: Callable[[str], None] = print
) -> tuple[Path, Score]:
    """Train one arm and score it; with `cfg.reuse`, an arm this code already trained and scored in
    `out` with the same key (a study cut off and run again, or extended by seeds) is read back."""
    key = arm_key(arm, data, n_demos, cfg, seed)
    if cfg.reuse and (done := _reused(out, key)) is not None:
        log(f"  {arm.name:<22} seed {seed}: {done[1].successes}/{done[1].episodes} (reused: {out / SCORE_FILE})")
        return done
    (out / SCORE_FILE).unlink(missing_ok=True)
    t = time.perf_counter()
    cams = (CAMERA,) if arm.camera else ()
    ckpt, _ = train_policy(data, out, replace(cfg.train, seed=seed), False, policy_type=arm.policy, cameras=cams)
    train_s = time.perf_counter() - t
    s = _score(cfg, arm.name, n_demos, seed, score(ckpt, cfg), train_s)
    saved = {"key": key, "checkpoint": str(ckpt.resolve()), "score": asdict(s)}
    (out / SCORE_FILE).write_text(json.dumps(saved, indent=1))
    log(
        f"  {arm.name:<22} seed {seed}: {s.successes}/{s.episodes} ({s.rate:.0%}), "
        f"{cfg.spec.error_label} {s.mean_error:.1f}, trained in {train_s:.0f} s"
    )
    return ckpt, s


def rescore(
    arm: Arm,
    data: Path,
    n_demos: int,
    cfg: SuiteConfig,
    seed: int,
    out: Path,
    action_steps: int,
    log: Callable[[str], None] = print,
) -> Score:
    """The arm `train_and_score` left in `out`, scored again executing `action_steps` steps per chunk
    (replanning more or less often, no retraining); read back while its key holds, as arms are."""
    key = {**arm_key(arm, data, n_demos, cfg, seed), "action_steps": action_steps}
    name = f"score_exec{action_steps}.json"
    if cfg.reuse and (done := _reused(out, key, name)) is not None:
        s = done[1]
        log(f"  {arm.name:<22} seed {seed}, {action_steps} steps per chunk: {s.successes}/{s.episodes} (reused)")
        return s
    trained = _reused(out, arm_key(arm, data, n_demos, cfg, seed))
    if trained is None:
        raise RuntimeError(f"{out}: no trained arm with this key to score again; train_and_score it first")
    ckpt = trained[0]
    s = _score(cfg, arm.name, n_demos, seed, score(ckpt, cfg, action_steps=action_steps), 0.0)
    (out / name).write_text(json.dumps({"key": key, "checkpoint": str(ckpt.resolve()), "score": asdict(s)}, indent=1))
    log(f"  {arm.name:<22} seed {seed}, {action_steps} steps per chunk: {s.successes}/{s.episodes} ({s.rate:.0%})")
    return s


# ---- studies ---------------------------------------------------------------------------------------------
ABLATION_ARMS = tuple(Arm(p, c) for p in ("dp", "bc", "ibc") for c in (False, True))


def ablation(cfg: SuiteConfig, seeds: Sequence[int] = (0,), log: Callable[[str], None] = print) -> list[Score]:
    """Every arm on the same demonstrations of the task's multimodal expert."""
    data = demos(cfg, cfg.n_demos, log=log)
    out = []
    for arm in ABLATION_ARMS:
        for s in seeds:
            run_dir = cfg.task_out / "ablation" / f"{arm.policy}_{'cam' if arm.camera else 'state'}_s{s}"
            out.append(train_and_score(arm, data, cfg.n_demos, cfg, s, run_dir, log)[1])
    return out


def demo_prefix(cfg: SuiteConfig, n: int, of: int, seed: int = 0, log: Callable[[str], None] = print) -> Path:
    """The first `n` kept demonstrations of the `of`-demonstration set from `seed` (nested subsets:
    a larger set holds every smaller one), written once and reused."""
    full = demos(cfg, of, seed, log)
    if n >= of:
        return full
    path = cfg.out / "data" / f"{cfg.spec.name}_first{n}_of{of}_s{seed}.zarr"

    def cut() -> None:
        rb = ReplayBuffer(full)
        if rb.n_episodes < n:
            raise ValueError(f"{full}: {rb.n_episodes} kept demonstrations, fewer than the {n} asked for")
        eps = [rb.get_episode(i) for i in range(n)]
        write_replay_buffer(path, eps, rb.rate_hz, [rb.episode_meta(i) for i in range(n)], overwrite=True)

    _written_once(path, {"first": n, "of": _demos_key(cfg, of, seed)}, cut)
    return path


def efficiency(
    cfg: SuiteConfig,
    sizes: Sequence[int] = (20, 40, 60, 80),
    seeds: Sequence[int] = tuple(range(5)),
    log: Callable[[str], None] = print,
) -> list[Score]:
    """DP with the camera; each seed its own demonstrations (the sizes nested: the first n of the
    largest set) and training seed."""
    out = []
    for n in sizes:
        for s in seeds:
            data = demo_prefix(cfg, n, max(sizes), seed=s, log=log)
            out.append(train_and_score(Arm("dp"), data, n, cfg, s, cfg.task_out / "efficiency" / f"n{n}_s{s}", log)[1])
    return out


def robustness(cfg: SuiteConfig, log: Callable[[str], None] = print) -> list[Score]:
    """The DP of the main configuration, scored on perturbed start poses and on held-out objects."""
    data = demos(cfg, cfg.n_demos, log=log)
    ckpt, base = train_and_score(Arm("dp"), data, cfg.n_demos, cfg, 0, cfg.task_out / "robustness" / "dp", log)
    base.condition = "nominal (train object, rest pose)"
    out = [base]
    conditions: list[tuple[str, ObjectSpec | None, float]] = [
        ("start pose perturbed by up to 1.5 mm per joint", None, 1.5),
        ("start pose perturbed by up to 3 mm per joint", None, 3.0),
    ]
    conditions += [(f"held-out object {obj.name}", obj, 0.0) for obj in cfg.spec.test_objects]
    for name, obj, perturb in conditions:
        s = _score(cfg, base.arm, base.n_demos, 0, score(ckpt, cfg, obj, perturb), 0.0, name)
        log(f"  {name:<48} {s.successes}/{s.episodes} ({s.rate:.0%}), {cfg.spec.error_label} {s.mean_error:.1f}")
        out.append(s)
    return out


def over_seeds(
    cfg: SuiteConfig,
    seeds: Sequence[int] = (0, 1),
    executed: Sequence[int] = (),
    log: Callable[[str], None] = print,
) -> list[Score]:
    """DP with the camera over training seeds, each on its own demonstrations (the seed's set, as
    efficiency's): the configuration's pooled rate, the figure issue 23's targets are set on. Each
    checkpoint is scored as trained and again executing each of `executed` steps per chunk. The runs
    go under seeds/<digest of the configuration>/s<seed>, so configurations compared keep their arms."""
    trained = cfg.train.n_action_steps
    tag = hashlib.sha256(json.dumps([asdict(cfg.train), asdict(cfg.direct), cfg.n_eval], default=str).encode())
    out = []
    for n in [trained, *(e for e in dict.fromkeys(executed) if e != trained)]:
        for s in seeds:
            data = demos(cfg, cfg.n_demos, seed=s, log=log)
            run_dir = cfg.task_out / "seeds" / tag.hexdigest()[:10] / f"s{s}"
            if n == trained:
                sc = train_and_score(Arm("dp"), data, cfg.n_demos, cfg, s, run_dir, log)[1]
            else:
                sc = rescore(Arm("dp"), data, cfg.n_demos, cfg, s, run_dir, n, log)
            sc.condition = f"{n}" + (" (as trained)" if n == trained else "")
            out.append(sc)
    return out


DAGGER_SEED = 200_000  # the resets the person corrects on: neither demonstrations nor evaluation


def _finetuned(cfg: SuiteConfig, before: Score, ckpt: Path, data: Sequence[Path], out: Path, steps: int) -> Score:
    """`tilde-policy finetune`'s job (the real path): `steps` more steps from `ckpt` on `data`, scored on
    the evaluation resets as `before` was."""
    t = time.perf_counter()
    overrides = {"steps": steps, "checkpoint_every": steps, "val_every": steps, "warmup_steps": 0}
    finetune(ckpt, [str(d) for d in data], out, overrides, progress=False)  # paths as the command line gives them
    return _score(cfg, before.arm, before.n_demos, before.seed, score(out, cfg), time.perf_counter() - t)


def dagger(
    cfg: SuiteConfig,
    n_rollouts: int = 20,
    takeover_s: float | None = None,
    finetune_steps: int = 1000,
    control: bool = True,
    log: Callable[[str], None] = print,
) -> list[Score]:
    """DP before and after one DAgger round: the policy runs on `n_rollouts` new resets; where it has
    not succeeded by `takeover_s` (None: half the task's evaluation episode, 3 s on Block Slide) the
    simulated person (the expert) takes over from the hand's pose, and the correction is recorded
    (kept when it succeeds). The policy is fine-tuned from its checkpoint on demonstrations plus
    corrections (`tilde-policy finetune`, the real path) and scored again on the same evaluation
    resets. `control`: also fine-tuned the same number of steps on the demonstrations alone, so
    that what the corrections add is told apart from what more training adds."""
    out = cfg.task_out / "dagger"
    data = demos(cfg, cfg.n_demos, log=log)
    ckpt, before = train_and_score(Arm("dp"), data, cfg.n_demos, cfg, 0, out / "dp", log)
    before.condition = f"before: {cfg.n_demos} demonstrations"
    rows = [before]
    if control:
        ctl = _finetuned(cfg, before, ckpt, [data], out / "dp_ctl", finetune_steps)
        ctl.condition = f"control: no corrections, {finetune_steps} fine-tuning steps on the demonstrations alone"
        log(f"  control: {ctl.successes}/{ctl.episodes} ({ctl.rate:.0%})")
        rows.append(ctl)
    lp, world, rest = load_policy(ckpt), World(cfg.spec.task(None)), cfg.spec.rest()
    person = cfg.spec.expert()
    takeover_s = cfg.eval_s / 2 if takeover_s is None else takeover_s
    episodes, metas, taken = [], [], 0
    for i in range(n_rollouts):
        dur = cfg.eval_s + takeover_s
        r = rollout(
            lp, world, DAGGER_SEED + i, rest, dur, cfg.direct, generator_seed=i, takeover_s=takeover_s, expert=person
        )
        taken += r.correction is not None
        if r.correction is not None and r.correction_success:
            episodes.append(r.correction)
            metas.append({"seed": DAGGER_SEED + i, "tags": ["dagger"], "takeover_s": takeover_s})
    log(f"  DAgger: the person took over in {taken}/{n_rollouts} rollouts; {len(episodes)} corrections kept")
    if not episodes:
        return rows
    corr = write_replay_buffer(out / "corrections.zarr", episodes, cfg.direct.rate_hz, metas, overwrite=True)
    after = _finetuned(cfg, before, ckpt, [data, corr.path], out / "dp_ft", finetune_steps)
    after.condition = f"after: + {len(episodes)} corrections, {finetune_steps} fine-tuning steps"
    log(f"  after DAgger: {after.successes}/{after.episodes} ({after.rate:.0%})")
    return [*rows, after]


STUDIES: dict[str, Callable[..., list[Score]]] = {
    "dagger": dagger,
    "ablation": ablation,
    "efficiency": efficiency,
    "robustness": robustness,
    "seeds": over_seeds,
}


# ---- tables ------------------------------------------------------------------------------------------------
def table(study: str, scores: Sequence[Score], error_label: str = "mean error") -> str:
    if study in ("robustness", "dagger"):
        rows = [f"| condition | success | {error_label} |", "|---|---|---|"]
        rows += [f"| {s.condition} | {s.successes}/{s.episodes} ({s.rate:.0%}) | {s.mean_error:.1f} |" for s in scores]
        return "\n".join(rows)

    def key(s: Score) -> str:
        return s.arm if study == "ablation" else s.condition if study == "seeds" else f"{s.n_demos} demos"

    first = {"ablation": "policy", "seeds": "steps executed per chunk"}.get(study, "demonstrations")
    rate = "success" if study == "ablation" else "success (pooled)" if study == "seeds" else "success (mean of seeds)"
    head = f"| {first} | {rate} | per seed | {error_label} |"
    groups: dict[str, list[Score]] = {}
    for s in scores:
        groups.setdefault(key(s), []).append(s)
    rows = [head, "|---|---|---|---|"]
    for name, g in groups.items():
        ok, n = sum(s.successes for s in g), sum(s.episodes for s in g)
        per = ", ".join(f"{s.successes}/{s.episodes}" for s in g)
        rows.append(f"| {name} | {ok}/{n} ({ok / max(1, n):.0%}) | {per} | {np.mean([s.mean_error for s in g]):.1f} |")
    return "\n".join(rows)


def write_results(
    study: str, scores: Sequence[Score], command: str, path: Path = RESULTS_MD, task: str = "block_slide"
) -> None:
    """Replace the study's block for `task` in docs/results.md (between its markers) with the new table."""
    text = path.read_text() if path.exists() else "# Results\n"
    key = f"{study}:{task}"
    block = (
        f"<!-- study:{key} -->\nCommand: `{command}` ({time.strftime('%Y-%m-%d')})\n\n"
        f"{table(study, scores, task_spec(task).error_label)}\n<!-- /study:{key} -->"
    )
    pattern = re.compile(rf"<!-- study:{re.escape(key)} -->.*?<!-- /study:{re.escape(key)} -->", re.S)
    text = pattern.sub(lambda _m: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    path.write_text(text)


def run(study: str, cfg: SuiteConfig, command: str, **kw: Any) -> list[Score]:
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    print(f"[{study} {cfg.task}] {command}")
    scores = STUDIES[study](cfg, **kw)
    cfg.task_out.mkdir(parents=True, exist_ok=True)
    (cfg.task_out / f"{study}.json").write_text(json.dumps([asdict(s) for s in scores], indent=1, default=str))
    write_results(study, scores, command, cfg.results, cfg.task)
    print(table(study, scores, cfg.spec.error_label))
    return scores

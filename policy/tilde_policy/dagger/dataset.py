"""The corrections' replay buffer, built so fine-tuning can mix it with the demos'.

    build_corrections("corrections", "corrections.zarr", like="demos.zarr")
    # tilde-policy finetune --from runs/dp --data demos.zarr corrections.zarr --out runs/dp-ft

Only complete episodes tagged "dagger" go in. With `like` (the demos' buffer) the rate,
the cameras and the stored frame size are the demos', so both buffers cut the same
windows and the policy's crop fits both.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from tilde_policy.config.configuration_dagger import DAGGER_TAG
from tilde_sdk.dataset import BuildConfig, BuildReport, ReplayBuffer, build_replay_buffer
from tilde_sdk.desired_source import DesiredSource


def like_buffer(path: str | Path) -> tuple[float, list[str], tuple[int, int] | None]:
    """(rate_hz, cameras, frame size) of an existing replay buffer; ValueError if its
    cameras' frames differ in size (one build resizes every camera to one size)."""
    rb = ReplayBuffer(path)
    cams = list(rb.cameras)
    sizes = {tuple(int(v) for v in rb["img_" + c].shape[1:3]) for c in cams}
    if len(sizes) > 1:
        raise ValueError(f"{path}: cameras {cams} have frames of different sizes {sorted(sizes)}; build per camera")
    size = sizes.pop() if sizes else None
    return rb.rate_hz, cams, (size[0], size[1]) if size is not None else None


def build_corrections(
    recordings: str | Path | Sequence[str | Path],
    out: str | Path,
    *,
    like: str | Path | None = None,
    rate_hz: float | None = None,
    image_size: tuple[int, int] | None = None,
    cameras: Sequence[str] | None = None,
    action_source: DesiredSource = "auto",
    tags: Sequence[str] = (DAGGER_TAG,),
    overwrite: bool = False,
) -> BuildReport:
    """Builds `out` from the corrections under `recordings`; explicit arguments win over `like`."""
    like_rate, like_cams, like_size = like_buffer(like) if like is not None else (None, None, None)
    rate = rate_hz if rate_hz is not None else like_rate
    if rate is None:
        raise ValueError("give rate_hz or like (the demos' replay buffer): the corrections must match its rate")
    roots = [Path(recordings)] if isinstance(recordings, (str, Path)) else [Path(r) for r in recordings]
    cfg = BuildConfig(
        rate_hz=float(rate),
        image_size=image_size if image_size is not None else like_size,
        cameras=list(cameras) if cameras is not None else like_cams,
        action_source=action_source,
        overwrite=overwrite,
        tags=(tags,) if isinstance(tags, str) else tuple(tags),  # a lone str is one tag
    )
    return build_replay_buffer(roots, Path(out), cfg)

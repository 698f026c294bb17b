"""An .rrd file read back with rerun's own reader (rerun.chunk.RrdReader): per entity, its timelines
(seconds) and component columns, in the order they were sent, and its static components."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
from rerun.chunk import RrdReader

ROW_ID = "rerun.controls.RowId"


@dataclass
class Entity:
    rows: int = 0
    times: dict[str, list[npt.NDArray[np.float64]]] = field(default_factory=dict)
    values: dict[str, list[Any]] = field(default_factory=dict)
    static: dict[str, Any] = field(default_factory=dict)

    def time(self, timeline: str) -> npt.NDArray[np.float64]:
        return np.concatenate(self.times[timeline]) if timeline in self.times else np.zeros(0)

    def column(self, component: str) -> list[Any]:
        return self.values.get(component, [])

    def scalars(self) -> npt.NDArray[np.float64]:
        return np.asarray([row[0] for row in self.column("Scalars:scalars")], dtype=np.float64)


def read_rrd(path: Path) -> dict[str, Entity]:
    out: dict[str, Entity] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        ent = out.setdefault(chunk.entity_path.lstrip("/"), Entity())
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name == ROW_ID:
                continue
            col = batch.column(name)
            if pa.types.is_duration(col.type):
                ns = col.cast(pa.int64()).to_numpy(zero_copy_only=False)
                ent.times.setdefault(name, []).append(np.asarray(ns, dtype=np.float64) * 1e-9)
            elif chunk.is_static:
                ent.static[name] = col.to_pylist()[-1]
            else:
                ent.values.setdefault(name, []).extend(col.to_pylist())
        if not chunk.is_static:
            ent.rows += chunk.num_rows
    return out

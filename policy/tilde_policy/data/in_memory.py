"""A dataset's items computed once and kept: valid when the dataset has no random augmentation,
and then training costs the model's compute only, not zarr reads per item."""

from __future__ import annotations

from typing import Any

from torch.utils.data import Dataset


class InMemoryWindows(Dataset[dict[str, Any]]):
    def __init__(self, ds: Dataset[dict[str, Any]], n: int) -> None:
        self.items = [ds[i] for i in range(n)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.items[i]

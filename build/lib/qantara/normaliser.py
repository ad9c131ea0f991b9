"""Per-dimension z-scoring of the non-pixel columns: fitted on the data, stored with it
(the dataset's stats JSON) and with every checkpoint, applied again at inference."""

from __future__ import annotations

import math

import numpy as np
import torch

from .errors import DatasetError, QantaraError


class Normaliser:
    """mean / std per column name, each a float32 vector of the column's width."""

    def __init__(self, mean: dict[str, np.ndarray], std: dict[str, np.ndarray]):
        self.mean, self.std = mean, std

    def __eq__(self, other) -> bool:
        return isinstance(other, Normaliser) and self.to_json() == other.to_json()

    @classmethod
    def fit(cls, columns: dict[str, np.ndarray]) -> Normaliser:
        mean, std = {}, {}
        for name, v in columns.items():
            v = np.asarray(v, np.float64).reshape(len(v), -1)
            ok = ~np.isnan(v).any(axis=1)
            inf = np.flatnonzero(ok & ~np.isfinite(v).all(axis=1))
            if inf.size:
                raise DatasetError(f"column {name!r} is infinite at row {int(inf[0])}")
            if not ok.any():
                raise DatasetError(f"column {name!r} has no finite row to fit statistics on")
            m, s = v[ok].mean(0), v[ok].std(0)
            s[s < 1e-8] = 1.0
            mean[name], std[name] = m.astype(np.float32), s.astype(np.float32)
        return cls(mean, std)

    def normalise(self, name: str, x: np.ndarray) -> np.ndarray:
        return (x - self.mean[name]) / self.std[name]

    def denormalise(self, name: str, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        if isinstance(x, torch.Tensor):
            m = torch.as_tensor(self.mean[name], device=x.device, dtype=x.dtype)
            s = torch.as_tensor(self.std[name], device=x.device, dtype=x.dtype)
            return x * s + m
        return x * self.std[name] + self.mean[name]

    def to_json(self) -> dict:
        return {
            "mean": {k: v.tolist() for k, v in self.mean.items()},
            "std": {k: v.tolist() for k, v in self.std.items()},
        }

    @classmethod
    def from_json(
        cls,
        d: object,
        source: str = "normaliser",
        widths: dict[str, int] | None = None,
        error: type[QantaraError] = DatasetError,
    ) -> Normaliser:
        """Read what `to_json` wrote; anything else is `error` naming `source` and the problem.

        `widths` (column -> number of dimensions), when known, must match: statistics of
        another dataset would broadcast silently.
        """

        def bad(problem: str):
            return error(f"{source}: {problem}")

        if not isinstance(d, dict) or set(d) != {"mean", "std"}:
            raise bad("must be a mapping with exactly 'mean' and 'std'")
        if not isinstance(d["mean"], dict) or not isinstance(d["std"], dict):
            raise bad("'mean' and 'std' must map column names to lists of numbers")
        if set(d["mean"]) != set(d["std"]):
            raise bad(f"'mean' has columns {sorted(d['mean'])}, 'std' {sorted(d['std'])}")
        if "action" not in d["mean"]:
            raise bad("has no statistics for column 'action'")
        mean, std = {}, {}
        for name in d["mean"]:
            for part, out in (("mean", mean), ("std", std)):
                v = d[part][name]
                if not isinstance(v, list) or not v or not all(_finite(x) for x in v):
                    raise bad(f"{part} of {name!r} must be a non-empty list of finite numbers")
                out[name] = np.asarray(v, np.float32)
            if mean[name].shape != std[name].shape:
                raise bad(f"mean and std of {name!r} differ in length")
            if not (std[name] > 0).all():
                raise bad(f"std of {name!r} must be > 0")
            if widths and name in widths and len(mean[name]) != widths[name]:
                raise bad(
                    f"statistics of {name!r} have {len(mean[name])} dimensions, the column "
                    f"has {widths[name]}"
                )
        return cls(mean, std)


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

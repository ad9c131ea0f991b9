"""Input checks shared by every environment: bad actions fail loudly, with the env's name."""

from __future__ import annotations

import numpy as np


def checked_action(action, dim: int, env_name: str) -> np.ndarray:
    """A flat float64 action of `dim` finite numbers, clipped to [-1, 1]; else ValueError."""
    a = np.asarray(action, np.float64).reshape(-1)
    if a.shape != (dim,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{env_name} action must be {dim} finite numbers, got {action!r}")
    return np.clip(a, -1.0, 1.0)

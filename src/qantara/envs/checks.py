"""Pieces shared by the environments: the action check (bad actions fail loudly, with the
env's name), angle wrapping and the gymnasium step result."""

from __future__ import annotations

import numpy as np


def checked_action(action, dim: int, env_name: str) -> np.ndarray:
    """A flat float64 action of `dim` finite numbers, clipped to [-1, 1]; else ValueError."""
    a = np.asarray(action, np.float64).reshape(-1)
    if a.shape != (dim,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{env_name} action must be {dim} finite numbers, got {action!r}")
    return np.clip(a, -1.0, 1.0)


def wrap_angle(a):
    """Angle(s) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def step_result(obs: dict, success: bool, state: np.ndarray) -> tuple:
    """gymnasium's (obs, reward, terminated, truncated, info): reward 1 on success, no end."""
    return obs, float(success), False, False, {"success": success, "state": state}

"""Pieces shared by the environments: the action check (bad actions fail loudly, with the
env's name), angle wrapping and the gymnasium step result."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError


def checked_action(action, dim: int, env_name: str) -> np.ndarray:
    """A flat float64 action of `dim` finite numbers, clipped to [-1, 1]; else ValueError."""
    a = np.asarray(action, np.float64).reshape(-1)
    if a.shape != (dim,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{env_name} action must be {dim} finite numbers, got {action!r}")
    return np.clip(a, -1.0, 1.0)


def checked_state(state, sizes: tuple[int, ...], env_name: str, what: str = "state") -> np.ndarray:
    """A flat float64 copy of `state` whose length is one of `sizes`, all finite; else
    ValueError naming the env, what was expected and what came."""
    s = np.asarray(state, np.float64).reshape(-1)
    if s.shape[0] not in sizes or not np.all(np.isfinite(s)):
        expected = " or ".join(str(n) for n in sizes)
        raise ValueError(
            f"{env_name} {what} must be {expected} finite numbers, got shape {s.shape}: {s!r}"
        )
    return s.copy()


def wrap_angle(a):
    """Angle(s) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def step_info(success: bool, state: np.ndarray) -> dict:
    """`is_success` is gymnasium's (and LeRobot's) key; `success` is kept for our callers."""
    return {"success": bool(success), "is_success": bool(success), "state": state}


def checked_render_mode(render_mode: str | None) -> str | None:
    """Our envs render RGB arrays only (gymnasium's render_mode="rgb_array", or None)."""
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
    return render_mode


def pipeline_resize(img: np.ndarray, size: int) -> np.ndarray:
    """A rendered frame at the model's size as the benchmark's data pipeline makes it
    (stable-worldmodel's pixel wrapper: PIL's bilinear filter); unchanged at its own size."""
    if img.shape[0] == size and img.shape[1] == size:
        return img
    from PIL import Image

    return np.asarray(Image.fromarray(img).resize((size, size), Image.BILINEAR))

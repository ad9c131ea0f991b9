"""Dataset statistics that bear on evaluation: how many 25-step windows start solved.

A window (s, s + 25) of an episode "starts solved" when the env's own success
test already holds between the state at s and the goal state at s + 25; such
starts inflate a success rate, so they are counted and reported.
"""

from __future__ import annotations

import os

import numpy as np

from .. import envs
from ..config import GOAL_OFFSET
from .hdf5 import open_dataset, validate


def window_starts(ep_len, ep_off, goal_offset: int = GOAL_OFFSET) -> np.ndarray:
    return np.concatenate(
        [off + np.arange(max(n - goal_offset, 0)) for n, off in zip(ep_len, ep_off)]
    ).astype(np.int64)


def started_solved(
    env_name: str, path: str | os.PathLike, max_windows: int | None = None, seed: int = 0
) -> dict:
    """Count windows whose start already satisfies the env's success test for their goal."""
    with open_dataset(path) as f:
        cols = validate(path, f, state_columns=("state",))
        state = cols["state"][()]
        rows = window_starts(cols["ep_len"][()], cols["ep_offset"][()])
        if "rendered" in cols:  # only starts an evaluation can use
            r = cols["rendered"][()].astype(bool)
            rows = rows[r[rows] & r[rows + GOAL_OFFSET]]
    if max_windows is not None and len(rows) > max_windows:
        rows = np.sort(np.random.default_rng(seed).choice(rows, max_windows, replace=False))
    env = envs.make(env_name, image_size=16) if env_name == "tworoom" else envs.make(env_name)
    env.reset(seed=0)
    solved = 0
    for s in rows:
        env.set_state(state[s])
        env.set_goal_state(state[s + GOAL_OFFSET])
        solved += env.is_success()
    return {
        "windows": int(len(rows)),
        "started_solved": int(solved),
        "started_solved_fraction": float(solved / max(len(rows), 1)),
    }

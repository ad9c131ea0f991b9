"""Goal-conditioned evaluation (LeWM suite, SPEC section 4), all episodes in lockstep.

Episode i starts at a dataset row of step s <= ep_len - 26 and has as goal the
same episode's state and frame at s + 25; the policy gets 50 env steps; the
episode succeeds if the env reports the goal reached at any step. Starts that
are already solved are counted and reported (they inflate SR).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .. import envs
from ..config import GOAL_OFFSET
from ..data.hdf5 import MAX_IMAGE_SIDE, DatasetError, env_attribute, open_dataset, validate
from ..data.stats import window_starts
from ..errors import ConfigError

BUDGET = 50


@dataclass
class EpisodeStarts:
    rows: np.ndarray  # dataset row of each start
    goal_rows: np.ndarray  # row + 25
    episode: np.ndarray
    step: np.ndarray
    skipped_episodes: int = 0  # too short for a goal 25 steps after a start


def sample_starts(
    ep_len: np.ndarray,
    ep_offset: np.ndarray,
    n: int,
    seed: int,
    goal_offset: int = GOAL_OFFSET,
    rendered: np.ndarray | None = None,
) -> EpisodeStarts:
    """Uniform over every valid (episode, s) with s <= ep_len - 1 - goal_offset (and, for
    datasets that rendered only some rows, with start and goal frames rendered)."""
    ep_len, ep_offset = np.asarray(ep_len), np.asarray(ep_offset)
    rows = window_starts(ep_len, ep_offset, goal_offset)
    if rendered is not None:
        rendered = np.asarray(rendered).astype(bool)
        rows = rows[rendered[rows] & rendered[rows + goal_offset]]
    if len(rows) == 0:
        raise DatasetError(f"no episode start leaves room for a goal {goal_offset} steps later")
    rows = rows[np.random.default_rng(seed).choice(len(rows), size=n, replace=len(rows) < n)]
    ep = np.searchsorted(ep_offset, rows, side="right") - 1
    skipped = int((ep_len <= goal_offset).sum())
    return EpisodeStarts(rows, rows + goal_offset, ep, rows - ep_offset[ep], skipped)


def load_eval_data(path: str | os.PathLike, starts_seed: int, episodes: int) -> dict:
    """Starts, goal states and goal frames of `episodes` evaluation episodes."""
    with open_dataset(path) as f:
        cols = validate(path, f, min_len=1, state_columns=("state",))
        ep_len, ep_off = cols["ep_len"][()], cols["ep_offset"][()]
        rendered = cols["rendered"][()] if "rendered" in cols else None
        st = sample_starts(ep_len, ep_off, episodes, starts_seed, rendered=rendered)
        # h5py reads strictly increasing rows; starts repeat when episodes > windows
        uniq, inverse = np.unique(st.goal_rows, return_inverse=True)
        goal_px = cols["pixels"][uniq][inverse]
        state = cols["state"][()]
        env_name = env_attribute(path, f)
        image_size = f.attrs.get("image_size", cols["pixels"].shape[1])
        if not isinstance(image_size, int | np.integer) or not 1 <= image_size <= MAX_IMAGE_SIDE:
            raise DatasetError(f"{path}: attribute 'image_size' is not a size: {image_size!r}")
    return {
        "starts": st,
        "start_state": state[st.rows],
        "goal_state": state[st.goal_rows],
        "goal_pixels": goal_px,
        "env": env_name,
        "image_size": int(image_size),
    }


def run_episodes(
    env_name: str,
    policy,
    data: dict,
    seed: int,
    budget: int = BUDGET,
    progress: bool = True,
    record: int = 0,
    desc: str = "eval",
) -> dict:
    """Run every episode in lockstep with one batched policy call per env step."""
    n = len(data["start_state"])
    env_list = [envs.make(env_name, image_size=data["image_size"]) for _ in range(n)]
    # Frames are drawn only when the policy will read them (a new plan or chunk) or the
    # episode is recorded: rendering never changes an env's dynamics, and drawing frames
    # nobody reads is most of Cube's evaluation time.
    drawn_on_read = np.array(
        [hasattr(policy, "reads_next_obs") and hasattr(env, "render_pixels") for env in env_list]
    )
    for i in np.flatnonzero(drawn_on_read):
        env_list[i].render_pixels = False
    obs = []
    for i, env in enumerate(env_list):
        o, _ = env.reset(seed=seed * 100_003 + i)
        env.set_state(data["start_state"][i])
        env.set_goal_state(data["goal_state"][i])
        obs.append(env.render())
    started = np.array([env.is_success() for env in env_list])
    success = started.copy()
    first_success = np.where(started, 0, -1)
    policy.reset(n, seed=seed)
    goal = data["goal_pixels"]
    frames = [[] for _ in range(min(record, n))]
    policy_seconds, active_steps, locksteps = 0.0, 0, 0
    episode_seconds = np.zeros(n)  # each call's time shared by the episodes it served
    episode_steps = np.zeros(n, np.int64)
    for t in tqdm(range(budget), desc=desc, disable=not progress, leave=False):
        if success.all():
            break
        if t > 0 and drawn_on_read.any():
            reads = policy.reads_next_obs
            for i in np.flatnonzero(drawn_on_read):
                if (reads and not success[i]) or i < len(frames):
                    obs[i] = env_list[i].render()
        px = np.stack(obs)
        for i in range(len(frames)):
            frames[i].append(np.concatenate([px[i], goal[i]], axis=1))
        # a solved episode's outcome is settled: it gets no new plan and is not stepped
        active = ~success
        t0 = time.perf_counter()
        actions = policy.act(px, goal, active=active)
        dt = time.perf_counter() - t0
        policy_seconds += dt
        active_steps += int(active.sum())
        locksteps += 1
        episode_seconds[active] += dt / active.sum()
        episode_steps[active] += 1
        for i in np.flatnonzero(active):
            o, _, _, _, info = env_list[i].step(actions[i])
            obs[i] = o["pixels"]
            if info["success"]:
                success[i], first_success[i] = True, t + 1
    return {
        "success": success,
        "started_solved": started,
        "first_success": first_success,
        # throughput: one episode's env step, amortised over the lockstep batch (unsolved
        # episodes); the paper's latency is measured apart, one episode at a time
        "ms_per_step": 1000.0 * policy_seconds / max(active_steps, 1),
        "ms_per_lockstep": 1000.0 * policy_seconds / max(locksteps, 1),
        "policy_seconds": policy_seconds,
        "env_steps": active_steps,
        "episode_seconds": episode_seconds,
        "episode_steps": episode_steps,
        "frames": frames,
    }


def measure_latency(
    env_name: str,
    policy,
    data: dict,
    episodes: int = 5,
    warmup: int = 1,
    steps: int = 25,
    seed: int = 0,
) -> dict:
    """The paper's latency: policy wall clock per env step, one episode at a time (batch 1).

    Each episode runs `steps` env steps whatever happens (25 = one CEM plan of 5 tokens x
    frameskip 5, or five BC / video-inverse calls), so every call is amortised over the
    steps it serves. The first `warmup` episodes are discarded; returns the median.
    """
    n = warmup + episodes
    if len(data["start_state"]) < n:
        raise ConfigError(
            f"latency needs {n} evaluation starts, the data gave {len(data['start_state'])}"
        )
    per_episode = []
    env = envs.make(env_name, image_size=data["image_size"])
    for i in range(n):
        env.reset(seed=seed * 100_003 + i)
        env.set_state(data["start_state"][i])
        env.set_goal_state(data["goal_state"][i])
        obs, goal = env.render(), data["goal_pixels"][i : i + 1]
        policy.reset(1, seed=seed + i)
        seconds = 0.0
        for _ in range(steps):
            t0 = time.perf_counter()
            action = policy.act(obs[None], goal)
            seconds += time.perf_counter() - t0
            o, *_ = env.step(action[0])
            obs = o["pixels"]
        per_episode.append(1000.0 * seconds / steps)
    timed = per_episode[warmup:]
    return {
        "latency_ms_per_step": float(np.median(timed)),
        "latency_ms_per_step_episodes": timed,
        "latency_episodes": episodes,
        "latency_warmup_episodes": warmup,
        "latency_steps_per_episode": steps,
    }

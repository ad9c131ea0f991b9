"""Run an environment's scripted collector in worker processes and write one HDF5 file.

Episode i is generated from the seed sequence (seed, i) alone, so the file's
contents do not depend on the number of workers.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import envs
from ..errors import ConfigError
from .hdf5 import EpisodeWriter

_worker_env = None
_worker_args: tuple = ()


def _init_worker(env_name: str, env_kwargs: dict, max_steps: int, collector_kwargs: dict) -> None:
    global _worker_env, _worker_args
    os.environ.setdefault("LP_NUM_THREADS", "1")  # one render thread per process (MuJoCo)
    _worker_env = envs.make(env_name, **env_kwargs)
    _worker_args = (env_name, max_steps, collector_kwargs)


def _run(job: tuple[int, int]) -> dict:
    seed, index = job
    env_name, max_steps, collector_kwargs = _worker_args
    rng = np.random.default_rng([seed, index])
    return envs.spec(env_name).run_episode(_worker_env, rng, max_steps, **collector_kwargs)


def collect(
    env_name: str,
    episodes: int,
    out: str | os.PathLike,
    seed: int = 0,
    workers: int = 2,
    image_size: int = 64,
    max_steps: int | None = None,
    progress: bool = True,
    collector_kwargs: dict | None = None,
    env_kwargs: dict | None = None,
) -> dict:
    """Generate `episodes` episodes with the env's collector; returns summary stats."""
    collector_kwargs = collector_kwargs or {}
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    spec = envs.spec(env_name)
    spec.check_collector(collector_kwargs)
    max_steps = max_steps or spec.episode_steps
    env_kwargs = {"image_size": image_size, **(env_kwargs or {})}
    attrs = {
        "env": env_name,
        "seed": seed,
        "image_size": image_size,
        "collector": spec.description,
        "policy": collector_kwargs.get("policy", (spec.policies or ("default",))[0]),
        "env_kwargs": json.dumps(env_kwargs),
        "collector_kwargs": json.dumps(collector_kwargs),
    }
    jobs = [(seed, i) for i in range(episodes)]
    t0 = time.perf_counter()
    steps = 0
    bar = tqdm(total=episodes, desc=f"collect {env_name}", unit="ep", disable=not progress)
    with EpisodeWriter(out, attrs) as writer:
        if workers == 1:
            _init_worker(env_name, env_kwargs, max_steps, collector_kwargs)
            results = map(_run, jobs)
            pool = None
        else:
            ctx = mp.get_context("spawn")
            pool = ctx.Pool(
                workers, _init_worker, (env_name, env_kwargs, max_steps, collector_kwargs)
            )
            results = pool.imap(_run, jobs, chunksize=4)
        try:
            for ep in results:
                writer.append(ep)
                steps += len(ep["action"]) - 1
                bar.update(1)
        finally:
            if pool is not None:
                pool.terminate()
            bar.close()
    dt = time.perf_counter() - t0
    return {
        "env": env_name,
        "episodes": episodes,
        "env_steps": steps,
        "seconds": dt,
        "env_steps_per_s": steps / dt,
        "workers": workers,
        "image_size": image_size,
        "path": str(Path(out)),
    }

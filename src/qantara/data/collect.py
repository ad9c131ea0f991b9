"""Run an environment's scripted collector in worker processes and write one HDF5 file.

Episode i is generated from the seed sequence (seed, i) alone, so the file's
contents depend neither on the number of workers nor on how often a killed
collection was resumed.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from .. import atomic, envs
from ..errors import ConfigError
from .hdf5 import EpisodeWriter, content_sha256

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


SHARD_EPISODES = 50  # a killed collection loses at most this many episodes' work


def parts_folder(out: str | os.PathLike) -> Path:
    """Where a collection keeps its finished shards until the whole file is written."""
    out = Path(out)
    return out.with_name(out.name + ".parts")


def _shard_path(parts: Path, lo: int, hi: int) -> Path:
    return parts / f"episodes-{lo:07d}-{hi:07d}.h5"


def _check_same_collection(parts: Path, manifest: dict) -> None:
    """Shards are reused only by the collection that made them (same env, seed, collector,
    env options, episode length); another one is refused rather than silently mixed in."""
    path = parts / "collection.json"
    if path.exists():
        before = json.loads(path.read_text())
        diff = sorted(k for k in set(before) | set(manifest) if before.get(k) != manifest.get(k))
        if diff:
            said = ", ".join(f"{k}: {before.get(k)!r} there, {manifest.get(k)!r} now" for k in diff)
            raise ConfigError(
                f"{parts} holds the shards of another collection ({said}); remove that "
                "folder to start again, or collect to another --out"
            )
    else:
        atomic.write_json(path, manifest)


def _merge(parts: list[Path], out: str | os.PathLike, attrs: dict) -> tuple[int, float]:
    """One file from the shards, episode by episode; returns (env steps, collection s)."""
    steps, seconds = 0, 0.0
    with EpisodeWriter(out, attrs) as writer:
        for part in parts:
            with h5py.File(part, "r") as f:
                seconds += float(f.attrs["seconds"])
                names = [k for k in f if k not in ("ep_len", "ep_offset", "ep_idx", "step_idx")]
                for n, o in zip(f["ep_len"][()], f["ep_offset"][()], strict=True):
                    writer.append({k: f[k][o : o + n] for k in names})
                    steps += int(n) - 1
    return steps, seconds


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
    shard_episodes: int = SHARD_EPISODES,
) -> dict:
    """Generate `episodes` episodes with the env's collector; returns summary stats.

    Episodes are written in shards of `shard_episodes`, each committed atomically under
    OUT.parts/, then joined into `out` (the folder removed): run again after a kill, the
    same call generates only the shards that are missing (a Cube collection takes hours
    on two cores). "seconds" counts every run's collection time and the join.
    """
    collector_kwargs = collector_kwargs or {}
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if shard_episodes < 1:
        raise ConfigError(f"shard_episodes must be >= 1, got {shard_episodes}")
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
    parts = parts_folder(out)
    parts.mkdir(parents=True, exist_ok=True)
    _check_same_collection(parts, {**attrs, "max_steps": max_steps})
    ranges = [(lo, min(lo + shard_episodes, episodes)) for lo in range(0, episodes, shard_episodes)]
    todo = [(lo, hi) for lo, hi in ranges if not _shard_path(parts, lo, hi).exists()]
    jobs = [(seed, i) for lo, hi in todo for i in range(lo, hi)]
    done = episodes - len(jobs)
    bar = tqdm(
        total=episodes, initial=done, desc=f"collect {env_name}", unit="ep", disable=not progress
    )
    pool = None
    try:
        if not jobs:
            results = iter(())
        elif workers == 1:
            _init_worker(env_name, env_kwargs, max_steps, collector_kwargs)
            results = map(_run, jobs)
        else:
            ctx = mp.get_context("spawn")
            pool = ctx.Pool(
                workers, _init_worker, (env_name, env_kwargs, max_steps, collector_kwargs)
            )
            results = pool.imap(_run, jobs, chunksize=4)
        for lo, hi in todo:
            t0 = time.perf_counter()
            with EpisodeWriter(_shard_path(parts, lo, hi), attrs) as writer:
                for _ in range(lo, hi):
                    writer.append(next(results))
                    bar.update(1)
                writer.attrs["seconds"] = time.perf_counter() - t0  # written on commit
    finally:
        if pool is not None:
            pool.terminate()
        bar.close()
    t0 = time.perf_counter()
    steps, seconds = _merge([_shard_path(parts, lo, hi) for lo, hi in ranges], out, attrs)
    seconds += time.perf_counter() - t0
    shutil.rmtree(parts)
    return {
        "env": env_name,
        "episodes": episodes,
        "env_steps": steps,
        "seconds": seconds,
        "env_steps_per_s": steps / seconds,
        "workers": workers,
        "image_size": image_size,
        "path": str(Path(out)),
        "data_sha256": content_sha256(out),  # what results measured on this file record
        "resumed_episodes": done,  # found done in OUT.parts/ by this run
    }

"""Conformance of our four environments with stable-worldmodel's own code (the benchmark).

The same start states and action sequences step both implementations; we
measure the largest state divergence, the steps whose success flags differ and
the frames' mean absolute difference at 224 px and at the training size.
`run(env, sequences)` gives those figures; the tests assert them and
benchmarks/data/conformance.py writes them to results/data/conformance.json.

stable-worldmodel is a test-only dependency (Makefile: `pip install --no-deps
stable-worldmodel==0.1.1` plus loguru).

Its package `__init__` imports lancedb, its solvers and torchvision (which fails
beside the CPU torch), and each env folder's `__init__` imports an expert that
subclasses its policy module. So the package and those folders are entered as
bare module objects whose `__path__` is the installed folder: importing
`stable_worldmodel.envs.two_room.env` then runs that file and what it imports,
nothing else.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import types
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("MUJOCO_GL", "egl" if sys.platform.startswith("linux") else "glfw")

_BARE = (
    "stable_worldmodel",
    "stable_worldmodel.envs",
    "stable_worldmodel.envs.two_room",
    "stable_worldmodel.envs.pusht",
    "stable_worldmodel.envs.dmcontrol",
    "stable_worldmodel.envs.ogbench",
)


def root() -> Path | None:
    """The installed package folder, or None when stable-worldmodel is not installed."""
    if "stable_worldmodel" in sys.modules and hasattr(sys.modules["stable_worldmodel"], "__path__"):
        return Path(sys.modules["stable_worldmodel"].__path__[0])
    spec = importlib.util.find_spec("stable_worldmodel")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def _enter_bare_packages() -> None:
    base = root()
    if base is None:
        raise ModuleNotFoundError(
            "stable-worldmodel is not installed: pip install --no-deps stable-worldmodel==0.1.1"
        )
    for name in _BARE:
        if name in sys.modules:
            continue
        module = types.ModuleType(name)
        module.__path__ = [str(base.joinpath(*name.split(".")[1:]))]
        sys.modules[name] = module
        if "." in name:
            parent, child = name.rsplit(".", 1)
            setattr(sys.modules[parent], child, module)
    top = sys.modules["stable_worldmodel"]
    for sub in ("utils", "spaces"):  # what its spaces reach through `swm.` at run time
        if not hasattr(top, sub):
            setattr(top, sub, importlib.import_module(f"stable_worldmodel.{sub}"))


def load(module: str):
    """Import `stable_worldmodel.<module>` without any package `__init__` above it."""
    _enter_bare_packages()
    return importlib.import_module(f"stable_worldmodel.{module}")


def _oracle(name: str):
    if name == "tworoom":
        return load("envs.two_room.env").TwoRoomEnv()
    if name == "pusht":
        return load("envs.pusht.env").PushT(resolution=CANVAS)
    if name == "reacher":
        return load("envs.dmcontrol.reacher").ReacherDMControlWrapper(task="qpos_match")
    cube_cls = load("envs.ogbench.cube_env").CubeEnv
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        env = cube_cls(
            env_type="single",
            ob_type="pixels",  # the visual env's look (a translucent arm) is compiled in
            height=CANVAS,
            width=CANVAS,
            mode="data_collection",
            terminate_at_goal=False,
        )
        env.reset(seed=0)
    env._ob_type = "states"  # its observations would render every step; frames on request
    return env


CANVAS = 224
ENVS = ("tworoom", "pusht", "reacher", "cube")
# the action-sequence kinds per env: random within bounds, then contact-heavy ones
KINDS = {
    "tworoom": ("random", "wall", "door", "border"),
    "pusht": ("random", "push", "leave"),
    "reacher": ("random", "flail"),
    "cube": ("random", "press"),
}
GOAL_AHEAD = 25  # half the sequences aim at the state this many steps on (success tested)


@dataclass
class Sequence:
    """One compared sequence: its kind, per-step divergence and success flags."""

    kind: str
    divergence: list[float] = field(default_factory=list)
    ours_success: list[bool] = field(default_factory=list)
    theirs_success: list[bool] = field(default_factory=list)
    frame_diff: dict[int, float] = field(default_factory=dict)  # image size -> mean |diff|

    @property
    def first_divergence(self) -> int | None:
        """The first step whose divergence exceeds 1e-3 (None: never)."""
        over = np.flatnonzero(np.asarray(self.divergence) > 1e-3)
        return int(over[0]) + 1 if len(over) else None

    @property
    def success_mismatches(self) -> int:
        return int(np.sum(np.asarray(self.ours_success) != np.asarray(self.theirs_success)))


def _actions(name: str, kind: str, ours, rng: np.random.Generator, n: int) -> np.ndarray:
    """An open-loop action sequence of `kind`, planned from `ours`' current state."""
    dim = ours.action_space.shape[0]
    if kind == "random":
        return rng.uniform(-1, 1, (n, dim)).astype(np.float32)
    s = np.asarray(ours.get_state(), np.float64)
    if name == "tworoom":
        if kind == "wall":  # straight at the wall, a little noise
            d = np.array([np.sign(112.0 - s[0]), rng.uniform(-0.3, 0.3)])
        elif kind == "border":  # into a random corner
            d = rng.choice([-1.0, 1.0], 2)
        else:  # to the door, then across
            to_door = np.array([112.0, rng.uniform(30, 68)]) - s[:2]
            k = max(1, int(np.linalg.norm(to_door) / 5.0))
            first = np.repeat((to_door / np.linalg.norm(to_door))[None], k, 0)
            rest = np.repeat([[np.sign(112.0 - s[0]), 0.0]], max(n - k, 0), 0)
            d = np.concatenate([first, rest])[:n]
        return np.clip(d + rng.normal(0, 0.2, (n, 2)), -1, 1).astype(np.float32)
    if name == "pusht":
        if kind == "push":  # into the block and on, until it meets the board's edge
            d = (s[2:4] - s[:2]) / max(np.linalg.norm(s[2:4] - s[:2]), 1e-6)
            return np.clip(0.25 * d + rng.normal(0, 0.1, (n, 2)), -1, 1).astype(np.float32)
        d = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.5, 1.0, 2)  # off the board
        return np.clip(d + rng.normal(0, 0.1, (n, 2)), -1, 1).astype(np.float32)
    if name == "reacher":  # bang-bang flailing, switching every 3-8 steps
        out, t = np.zeros((n, dim), np.float32), 0
        while t < n:
            k = int(rng.integers(3, 9))
            out[t : t + k] = rng.choice([-1.0, 1.0], dim)
            t += k
        return out
    # cube: press down onto the table and the cube, gripper opening and closing
    out = rng.uniform(-1, 1, (n, dim))
    out[: n // 3, 2] = -1.0
    out[:, 4] = np.where((np.arange(n) // 10) % 2 == 0, 1.0, -1.0)
    return out.astype(np.float32)


def _start(name: str, ours, rng: np.random.Generator, seed: int) -> np.ndarray:
    """A start state in our format, drawn as our env's reset draws it."""
    if name == "tworoom":
        return ours.sample_start(rng)
    if name == "pusht":
        return ours.sample_state(rng)
    ours.reset(seed=seed)
    return ours.get_state()


def _reset(name: str, ours, theirs, start, goal, seed: int) -> None:
    ours.reset(seed=seed, options={"state": start, "goal_state": goal})
    if name == "tworoom":
        theirs.reset(seed=seed, options={"state": start, "target_state": goal})
    elif name == "pusht":
        theirs.reset(seed=seed, options={"state": start, "goal_state": goal})
    elif name == "reacher":
        qpos_qvel = np.asarray(start[:4], np.float64)
        theirs.reset(seed=seed, options={"state": qpos_qvel, "target_qpos": goal[:2]})
    else:
        nq = theirs._model.nq + theirs._model.nv
        theirs.reset(seed=seed, options={"state": np.asarray(start[:nq], np.float64)})
        theirs.set_target_pos(0, goal[14:17])
        theirs.post_step()  # its success flag for the new target


def _compared(name: str, env, theirs: bool) -> np.ndarray:
    """The positions compared: px (Two-Room, Push-T, angle in rad), rad (Reacher), qpos
    (Cube: m and rad)."""
    if name == "tworoom":
        return np.asarray(env.agent_position if theirs else env.get_state(), np.float64)
    if name == "pusht":
        return np.asarray(env._get_obs() if theirs else env.get_state(), np.float64)[:5]
    if name == "reacher":
        return np.array(env.env.physics.data.qpos if theirs else env.physics.data.qpos)
    return np.array(env._data.qpos if theirs else env.data.qpos)


def _divergence(name: str, a: np.ndarray, b: np.ndarray) -> float:
    d = np.abs(a - b)
    if name == "pusht":  # the block angle, both in [0, 2 pi)
        d[4] = min(d[4], 2 * np.pi - d[4])
    return float(d.max())


def _theirs_step(name: str, theirs, action: np.ndarray) -> bool:
    out = theirs.step(action.astype(np.float64) if name == "cube" else action)
    if name == "cube":
        return bool(out[4]["success"])
    return bool(out[2])


def run(
    name: str,
    sequences: int = 20,
    steps: int = 100,
    seed: int = 0,
    frame_sizes: tuple[int, ...] = (224, 64),
    frames_every: int = 1,
    progress: bool = False,
) -> list[Sequence]:
    """Compare `sequences` sequences of `steps` steps of env `name` with the benchmark.

    Kinds rotate over KINDS[name]; every other sequence aims at the state GOAL_AHEAD
    steps on along its own actions (so success flags are tested), the others at an
    unrelated state. Every sequence ends at its first success, as an episode does. Frames are
    compared at the end of every `frames_every`-th sequence.
    """
    from tqdm import tqdm

    from . import make
    from .checks import pipeline_resize

    if name not in ENVS:
        raise ValueError(f"conformance covers {ENVS}, not {name!r}")
    ours, theirs = make(name, image_size=CANVAS), _oracle(name)
    if hasattr(ours, "render_pixels"):
        ours.render_pixels = False  # frames are compared on request only
    rng = np.random.default_rng(seed)
    out = []
    for i in tqdm(range(sequences), desc=f"conformance {name}", disable=not progress):
        kind = KINDS[name][i % len(KINDS[name])]
        start = _start(name, ours, rng, seed * 10_000 + i)
        other = _start(name, ours, rng, seed * 10_000 + i + 5_000)
        ours.reset(seed=i, options={"state": start, "goal_state": other})
        actions = _actions(name, kind, ours, rng, steps)
        goal = other
        if i % 2 == 1:  # the goal = our own state GOAL_AHEAD steps along these actions
            for a in actions[:GOAL_AHEAD]:
                ours.step(a)
            goal = ours.get_state()
        _reset(name, ours, theirs, start, goal, seed=i)
        seq = Sequence(kind)
        for a in actions:
            theirs_success = _theirs_step(name, theirs, a)
            ours_success = bool(ours.step(a)[2])
            seq.divergence.append(
                _divergence(name, _compared(name, ours, False), _compared(name, theirs, True))
            )
            seq.ours_success.append(ours_success)
            seq.theirs_success.append(theirs_success)
            if ours_success or theirs_success:
                break  # the episode is over (dm_control would reset the benchmark's Reacher)
        if frames_every and i % frames_every == 0:
            reference = np.asarray(theirs.render())
            for size in frame_sizes:
                ours.image_size = size
                mine = np.asarray(ours.render(), np.int16)
                ref = pipeline_resize(reference, size).astype(np.int16)
                seq.frame_diff[size] = float(np.abs(mine - ref).mean())
            ours.image_size = CANVAS
        out.append(seq)
    return out


def summary(seqs: list[Sequence]) -> dict:
    """The figures results/data/conformance.json records for one environment."""
    worst = [max(s.divergence) for s in seqs]
    firsts = [s.first_divergence for s in seqs if s.first_divergence is not None]
    sizes = sorted({k for s in seqs for k in s.frame_diff})
    return {
        "sequences": len(seqs),
        "steps": int(sum(len(s.divergence) for s in seqs)),
        "kinds": sorted({s.kind for s in seqs}),
        "max_state_divergence": float(max(worst)),
        "median_state_divergence": float(np.median(worst)),
        "sequences_diverging_over_1e-3": len(firsts),
        "first_divergence_step_median": float(np.median(firsts)) if firsts else None,
        "success_mismatches": int(sum(s.success_mismatches for s in seqs)),
        "successes_benchmark": int(sum(any(s.theirs_success) for s in seqs)),
        "frames_compared": int(sum(1 for s in seqs if s.frame_diff)),
        "frame_mean_abs_diff_max": {
            str(k): float(max(s.frame_diff[k] for s in seqs if k in s.frame_diff)) for k in sizes
        },
    }

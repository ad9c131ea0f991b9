"""Push-T's scripted collectors: the expert (pusht_expert.py), and two simpler pushers
for variety; `collect_episode` records one episode of any of them. Kept apart from the
env (pusht.py), which knows no collector."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .pusht import (
    ACTION_SCALE,
    AGENT_RADIUS,
    BOARD,
    COVERAGE_TOL,
    PushTEnv,
    coverage,
    tee_outline,
)
from .pusht_expert import FixedGoalExpert


def _block_cog(env: PushTEnv) -> np.ndarray:
    return np.asarray(env.block.local_to_world(env.block.center_of_gravity))


def weak_action(env: PushTEnv, rng: np.random.Generator, waypoint: np.ndarray) -> np.ndarray:
    delta = (waypoint - np.asarray(env.agent.position)) / ACTION_SCALE
    return np.clip(delta + rng.normal(0, 0.1, 2), -1, 1)


class EdgePusher:
    """Goal-directed pushes toward random poses: pick a contact point on an outer face of
    the T (the edges of the union of its two boxes, shoulders included, by length),
    approach it from outside, push through it along the inward normal."""

    def __init__(self, env: PushTEnv, rng: np.random.Generator):
        self.env, self.rng = env, rng
        self.new_push()

    def new_push(self) -> None:
        env, rng = self.env, self.rng
        outline = tee_outline(*env.get_state()[2:5])
        edges = np.roll(outline, -1, axis=0) - outline
        lengths = np.linalg.norm(edges, axis=1)
        i = rng.choice(len(edges), p=lengths / lengths.sum())
        inward = np.array([-edges[i][1], edges[i][0]]) / lengths[i]  # the outline is CCW
        self.contact = outline[i] + rng.uniform(0.2, 0.8) * edges[i]
        self.approach = self.contact - inward * (AGENT_RADIUS + 25)
        self.direction = inward  # push inward, through the contact point
        self.phase, self.steps = "approach", 0
        self.push_len = rng.uniform(30, 90)

    def __call__(self) -> np.ndarray:
        env = self.env
        pos = np.asarray(env.agent.position)
        self.steps += 1
        if self.phase == "approach":
            goal = self.approach
            if np.linalg.norm(goal - pos) < 8 or self.steps > 15:
                self.phase, self.push_start = "push", pos.copy()
        if self.phase == "push":
            goal = pos + self.direction * 40
            if np.linalg.norm(pos - self.push_start) > self.push_len or self.steps > 30:
                self.new_push()
                goal = self.approach
        return np.clip((goal - pos) / ACTION_SCALE + self.rng.normal(0, 0.05, 2), -1, 1)


class WeakPusher:
    """Random pushes kept near the block: a random point near it, held for 3-7 steps."""

    def __init__(self, env: PushTEnv, rng: np.random.Generator):
        self.env, self.rng, self.waypoint, self.hold = env, rng, None, 0

    def __call__(self) -> np.ndarray:
        if self.hold <= 0:
            centre = _block_cog(self.env) + self.rng.normal(0, 50, 2)
            self.waypoint = np.clip(centre, 40, BOARD - 40)
            self.hold = int(self.rng.integers(3, 8))
        self.hold -= 1
        return weak_action(self.env, self.rng, self.waypoint)


POLICIES = ("expert", "mixed", "weak", "edges")


def collect_episode(
    env: PushTEnv, rng: np.random.Generator, max_steps: int = 300, policy: str = "expert"
) -> dict:
    """One episode. `expert` (default): the fixed-goal expert pushes the T to the drawn
    goal pose and the episode ends once coverage exceeds 0.95 (as DINO-WM's demos do);
    `weak`: random pushes near the block; `edges`: pushes through outer faces toward
    random poses; `mixed`: weak or edges, half each. `collector` records which
    (0 weak, 1 edges, 2 expert); `coverage` the goal coverage of every row."""
    if policy not in POLICIES:
        raise ConfigError(f"Push-T policy must be one of {POLICIES}, got {policy!r}")
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    if policy == "mixed":
        policy = "edges" if rng.random() < 0.5 else "weak"
    kinds = {"weak": (0, WeakPusher), "edges": (1, EdgePusher), "expert": (2, FixedGoalExpert)}
    code, make = kinds[policy]
    actor = make(env, rng)
    rows: dict[str, list] = {k: [] for k in ("pixels", "action", "proprio", "state", "coverage")}

    def record(o):
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())
        rows["coverage"].append(np.float32(coverage(env.get_state()[2:5])))

    record(obs)
    for _ in range(max_steps):
        if policy == "expert" and rows["coverage"][-1] > COVERAGE_TOL:
            break
        a = np.asarray(actor(), np.float32)  # step with exactly what is recorded
        rows["action"].append(a)
        obs, *_ = env.step(a)
        record(obs)
    rows["action"].append(np.full(2, np.nan, np.float32))
    out = {k: np.stack(v) for k, v in rows.items()}
    out["collector"] = np.full(len(out["action"]), code, np.int8)
    return out

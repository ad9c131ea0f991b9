"""DMC Reacher-Hard (dm_control) with action repeat 2 and the LeWM `qpos_match` goal test.

State (what `set_state` takes and the dataset records): [shoulder, wrist, their
velocities, target x, target y]. Success: every joint within 0.05 rad of the
goal pose, comparing angle differences wrapped to (-pi, pi]: the shoulder is
unbounded (q and q + 2 pi are the same pose and the same picture).

The target is invisible by default, as stable-worldmodel renders Reacher (drawn,
it would be a per-episode distractor the goal frame does not need);
`draw_target=True` shows it. Success is checked after every control step of
the action repeat.

Looks: `original` (default) is the benchmark's picture: dm_control's own visual
settings rendered at 224 px, then resized to the model's size with PIL's
bilinear filter as its data pipeline does. `fast` renders straight at the
model's size with no shadows, no multisampling and no floor reflection (edges
aliased, no shadow on the floor): a collection-speed option, measured in
results/data/collect-looks.json.
"""

from __future__ import annotations

import os
import sys

from ..errors import ConfigError

# MuJoCo picks its GL backend at import: respect the user's MUJOCO_GL, else a working default
os.environ.setdefault("MUJOCO_GL", "egl" if sys.platform.startswith("linux") else "glfw")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from .checks import (  # noqa: E402
    checked_action,
    checked_render_mode,
    checked_state,
    pipeline_resize,
    step_info,
    wrap_angle,
)

LINK = 0.12  # both links (body offsets in reacher.xml)
TOLERANCE = 0.05  # rad, per joint
LOOKS = ("original", "fast")
CANVAS = 224  # the benchmark renders at this size, then resizes


class ReacherEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        image_size: int = 64,
        action_repeat: int = 2,
        look: str = "original",
        render_pixels: bool = True,
        draw_target: bool = False,
        render_mode: str | None = None,
    ):
        from dm_control import suite

        self.render_mode = checked_render_mode(render_mode)
        if look not in LOOKS:
            raise ConfigError(f"look must be one of {LOOKS}, got {look!r}")
        self.look = look
        self._env = suite.load("reacher", "hard", task_kwargs={"random": 0})
        self.physics = self._env.physics
        self.image_size, self.action_repeat = int(image_size), int(action_repeat)
        self.render_pixels = render_pixels
        self._substeps = max(1, round(self._env.control_timestep() / self.physics.timestep()))
        if look == "fast":
            q = self.physics.model.vis.quality
            q.shadowsize, q.offsamples = 0, 0
            self.physics.model.mat_reflectance[:] = 0
        if not draw_target:
            self.physics.named.model.geom_rgba["target", 3] = 0.0
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        s = self.image_size
        self.observation_space = gym.spaces.Dict(
            pixels=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            proprio=gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
        )
        self.goal_qpos = np.zeros(2)

    # -- state ------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        p = self.physics
        tgt = p.named.model.geom_pos["target"][:2]
        return np.concatenate([p.data.qpos, p.data.qvel, tgt]).astype(np.float32)

    def set_state(self, state) -> None:
        state = checked_state(state, (6,), "Reacher", "state (qpos, qvel, target xy)")
        p = self.physics
        with p.reset_context():
            p.data.qpos[:] = state[:2]
            p.data.qvel[:] = state[2:4]
            p.named.model.geom_pos["target", "x"] = state[4]
            p.named.model.geom_pos["target", "y"] = state[5]

    def set_goal_state(self, state) -> None:
        """The goal of `qpos_match`: the joint angles of a later state (qpos, or a full state)."""
        state = checked_state(state, (2, 6), "Reacher", "goal state (qpos, or a full state)")
        self.goal_qpos = state[:2]

    def is_success(self) -> bool:
        return bool(np.all(np.abs(self.physics.data.qpos - self.goal_qpos) < TOLERANCE))

    def fingertip(self) -> np.ndarray:
        return self.physics.named.data.geom_xpos["finger"][:2].copy()

    def target(self) -> np.ndarray:
        return self.physics.named.model.geom_pos["target"][:2].copy()

    # -- gymnasium API ----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._env.task._random = np.random.RandomState(int(self.np_random.integers(2**31)))
        self._env.reset()
        self.goal_qpos = self._sampled_goal()
        if options and "state" in options:
            self.set_state(options["state"])
        if options and "goal_state" in options:
            self.set_goal_state(options["goal_state"])
        return self._obs(), step_info(self.is_success(), self.get_state())

    def _sampled_goal(self) -> np.ndarray:
        """A goal pose for a reset without one: random joint angles (the shoulder in
        [-pi, pi), the wrist within its limits), never the start pose."""
        lo, hi = self.physics.named.model.jnt_range["wrist"]
        while True:
            goal = np.array([self.np_random.uniform(-np.pi, np.pi), self.np_random.uniform(lo, hi)])
            if np.any(np.abs(self.physics.data.qpos - goal) >= TOLERANCE):
                return goal

    def step(self, action):
        """`action_repeat` control steps (each of the task's physics substeps), stopping
        at the first that reaches the goal, as the benchmark's repeat loop stops."""
        a = checked_action(action, 2, "Reacher")
        p = self.physics
        success = False
        for _ in range(self.action_repeat):
            for _ in range(self._substeps):
                p.set_control(a)
                p.step()
            if self.is_success():
                success = True
                break
        obs = self._obs()
        return obs, float(success), success, False, step_info(success, self.get_state())

    def render(self) -> np.ndarray:
        if self.look == "fast":
            return self.physics.render(self.image_size, self.image_size, camera_id=0)
        return pipeline_resize(self.physics.render(CANVAS, CANVAS, camera_id=0), self.image_size)

    def _obs(self) -> dict:
        p = self.physics
        proprio = np.concatenate([p.data.qpos, p.data.qvel]).astype(np.float32)
        px = (
            self.render()
            if self.render_pixels
            else np.zeros((self.image_size, self.image_size, 3), np.uint8)
        )
        return {"pixels": px, "proprio": proprio}


def inverse_kinematics(point, q_now) -> np.ndarray:
    """Two-link IK (links 0.12 / 0.12) for a fingertip point; the branch nearest q_now."""
    x, y = point
    d2 = np.clip(x * x + y * y, 1e-8, (2 * LINK) ** 2 * 0.999)
    c2 = np.clip((d2 - 2 * LINK**2) / (2 * LINK**2), -1.0, 1.0)
    best, best_cost = None, np.inf
    for q2 in (np.arccos(c2), -np.arccos(c2)):
        q1 = np.arctan2(y, x) - np.arctan2(LINK * np.sin(q2), LINK + LINK * np.cos(q2))
        q = np.array([q_now[0] + wrap_angle(q1 - q_now[0]), q2])  # shoulder: nearest turn
        cost = np.abs(q - q_now).sum()
        if cost < best_cost:
            best, best_cost = q, cost
    return best


class ReacherExpert:
    """IK + PD: u = clip(10 (q* - q) - 0.5 qdot, -1, 1), plus N(0, sigma^2) action noise
    (sigma 0.2, the noise of LeWM's Reacher collector).

    The shoulder error is wrapped (it turns freely); the wrist is limited to
    +-2.79 rad, so its error is not (wrapping would push it through its stop).
    """

    def __init__(self, env: ReacherEnv, rng: np.random.Generator, noise: float = 0.2):
        self.env, self.rng, self.noise = env, rng, noise
        self.q_goal = env.physics.data.qpos.copy()

    def aim_at_point(self, point) -> None:
        self.q_goal = inverse_kinematics(point, self.env.physics.data.qpos.copy())

    def aim_at_qpos(self, qpos) -> None:
        self.q_goal = np.asarray(qpos, np.float64)

    def __call__(self) -> np.ndarray:
        p = self.env.physics
        err = self.q_goal - p.data.qpos
        err[0] = wrap_angle(err[0])
        u = 10.0 * err - 0.5 * p.data.qvel
        if self.noise > 0:
            u = u + self.rng.normal(0.0, self.noise, 2)
        return np.clip(u, -1.0, 1.0).astype(np.float32)


def random_reachable_point(rng: np.random.Generator) -> np.ndarray:
    r, th = rng.uniform(0.05, 0.22), rng.uniform(-np.pi, np.pi)
    return np.array([r * np.cos(th), r * np.sin(th)])


POLICIES = ("expert", "random", "mixed")


def collect_episode(
    env: ReacherEnv, rng: np.random.Generator, max_steps: int = 200, policy: str = "expert"
) -> dict:
    """`expert`: noisy IK+PD play, the env's target first, then a new internal target every
    30-50 steps. `random`: uniform actions in [-1, 1]^2 (LeWM evaluates Reacher on starts
    and goals of such data). `mixed`: expert or random, half each, drawn per episode, so a
    model sees both the expert's actions and those a planner's samples look like."""
    if policy not in POLICIES:
        raise ConfigError(f"Reacher policy must be one of {POLICIES}, got {policy!r}")
    if policy == "mixed":
        policy = "random" if rng.random() < 0.5 else "expert"
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    expert = ReacherExpert(env, rng)
    expert.aim_at_point(env.target())
    next_switch = int(rng.integers(30, 51))
    names = ("pixels", "action", "proprio", "state", "qpos", "qvel", "target")
    rows: dict[str, list] = {k: [] for k in names}

    def record(o):
        p = env.physics
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())
        rows["qpos"].append(p.data.qpos.astype(np.float32))
        rows["qvel"].append(p.data.qvel.astype(np.float32))
        rows["target"].append(env.target().astype(np.float32))

    record(obs)
    for t in range(max_steps):
        if policy == "random":
            rows["action"].append(rng.uniform(-1.0, 1.0, 2).astype(np.float32))
            obs, *_ = env.step(rows["action"][-1])
            record(obs)
            continue
        if t == next_switch:
            expert.aim_at_point(random_reachable_point(rng))
            next_switch += int(rng.integers(30, 51))
        a = expert()
        rows["action"].append(a)
        obs, *_ = env.step(a)
        record(obs)
    rows["action"].append(np.full(2, np.nan, np.float32))
    return {k: np.stack(v) for k, v in rows.items()}

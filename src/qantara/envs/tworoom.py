"""Two-Room: PLDM-style 2D navigation through a door in a wall, in numpy.

The world is a 64 x 64 square (world units = pixels of the default 64 px
image); a vertical wall splits it into two rooms joined by one door. The agent
is a point drawn as a Gaussian dot; the target is *not* drawn. Dynamics are
deterministic: the action noise of the PLDM data lives in the expert
(`TwoRoomExpert`), so a recorded action replays exactly from a recorded state.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from .checks import checked_action

WORLD = 64.0  # world side, in the units of the 64 px canvas


@dataclass(frozen=True)
class TwoRoomLayout:
    """Geometry of the PLDM defaults (all in world units)."""

    border: float = 5.0  # walls of this width frame the board
    wall_width: float = 3.0
    door_half: float = 4.0
    door_y: float = WORLD / 2
    max_step: float = 2.45  # displacement of a unit action
    # LeWM-suite success: 16 px on a 224 px canvas, i.e. 16 * 64 / 224 world units.
    success_radius: float = 16.0 * WORLD / 224.0
    dot_std: float = 1.7

    @property
    def wall_lo(self) -> float:
        return WORLD / 2 - self.wall_width / 2

    @property
    def wall_hi(self) -> float:
        return WORLD / 2 + self.wall_width / 2

    @property
    def lo(self) -> float:
        return self.border

    @property
    def hi(self) -> float:
        return WORLD - self.border


def _in_door(layout: TwoRoomLayout, y: float) -> bool:
    return abs(y - layout.door_y) <= layout.door_half


def move(layout: TwoRoomLayout, pos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """One deterministic step: pos + max_step * action, stopped by walls.

    Actions are clipped to [-1, 1] per axis. Crossing the wall band anywhere but
    through the door leaves the agent against the wall face it came from.
    """
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    new = pos + layout.max_step * a
    new = np.clip(new, layout.lo, layout.hi)
    x0, x1 = pos[0], new[0]
    lo, hi = layout.wall_lo, layout.wall_hi
    eps = 1e-3
    if x0 < lo <= x1 or (lo <= x1 <= hi and x0 < lo):
        # entering the band from the left: y where the path meets the face x = lo
        frac = (lo - x0) / max(x1 - x0, 1e-12)
        y_hit = pos[1] + frac * (new[1] - pos[1])
        if not (_in_door(layout, y_hit) and _in_door(layout, new[1])):
            new[0] = lo - eps
    elif x0 > hi >= x1 or (lo <= x1 <= hi and x0 > hi):
        frac = (x0 - hi) / max(x0 - x1, 1e-12)
        y_hit = pos[1] + frac * (new[1] - pos[1])
        if not (_in_door(layout, y_hit) and _in_door(layout, new[1])):
            new[0] = hi + eps
    elif lo <= x0 <= hi and not _in_door(layout, new[1]):
        # inside the doorway: the door posts stop vertical motion
        new[1] = np.clip(new[1], layout.door_y - layout.door_half, layout.door_y + layout.door_half)
    return new


def room_of(layout: TwoRoomLayout, x: float) -> int:
    """0 for the left room, 1 for the right one (the doorway counts as its nearer side)."""
    return 0 if x < WORLD / 2 else 1


class TwoRoomEnv(gym.Env):
    """Goal-conditioned Two-Room navigation.

    Observation: dict(pixels=(S, S, 3) uint8, proprio=(2,) agent xy, target=(2,)).
    State (what `set_state` takes and the dataset records): the agent xy.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, image_size: int = 64, max_episode_steps: int = 200, layout=None):
        if image_size < 16:
            raise ValueError(f"image_size must be >= 16, got {image_size}")
        self.layout = layout or TwoRoomLayout()
        self.image_size = int(image_size)
        self.max_episode_steps = max_episode_steps
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        s = self.image_size
        self.observation_space = gym.spaces.Dict(
            pixels=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            proprio=gym.spaces.Box(0.0, WORLD, (2,), np.float32),
            target=gym.spaces.Box(0.0, WORLD, (2,), np.float32),
        )
        self._background = self._draw_background()
        self._grid = (np.arange(s) + 0.5) * (WORLD / s)  # pixel centres in world units
        self.pos = np.array([WORLD / 4, WORLD / 2])
        self.target = np.array([3 * WORLD / 4, WORLD / 2])
        self.steps = 0

    # -- geometry helpers -------------------------------------------------
    def sample_free_point(self, rng: np.random.Generator, room: int | None = None) -> np.ndarray:
        """A uniform point inside one room (a margin of 1 from every wall)."""
        L = self.layout
        room = int(rng.integers(2)) if room is None else room
        xs = (L.lo + 1, L.wall_lo - 1) if room == 0 else (L.wall_hi + 1, L.hi - 1)
        return np.array([rng.uniform(*xs), rng.uniform(L.lo + 1, L.hi - 1)])

    def _draw_background(self) -> np.ndarray:
        s, L = self.image_size, self.layout
        c = (np.arange(s) + 0.5) * (WORLD / s)
        X, Y = np.meshgrid(c, c)  # X: column (x), Y: row (y)
        wall = (X < L.lo) | (X > L.hi) | (Y < L.lo) | (Y > L.hi)
        band = (X >= L.wall_lo) & (X <= L.wall_hi) & (np.abs(Y - L.door_y) > L.door_half)
        img = np.zeros((s, s, 3), np.uint8)
        img[wall | band] = (120, 120, 120)
        return img

    # -- gymnasium API ----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        start_room = int(rng.integers(2))
        self.pos = self.sample_free_point(rng, start_room)
        self.target = self.sample_free_point(rng, 1 - start_room)
        self.steps = 0
        if options:
            if "state" in options:
                self.set_state(options["state"])
            if "goal_state" in options:
                self.set_goal_state(options["goal_state"])
        return self._obs(), self._info()

    def step(self, action):
        action = checked_action(action, 2, "Two-Room")
        self.pos = move(self.layout, self.pos, action)
        self.steps += 1
        success = self.is_success()
        truncated = self.steps >= self.max_episode_steps
        return self._obs(), float(success), False, truncated, self._info()

    def set_state(self, state) -> None:
        """Place the agent at `state` = (x, y)."""
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.shape != (2,) or not np.all(np.isfinite(state)):
            raise ValueError(f"Two-Room state must be (x, y), got {state!r}")
        self.pos = state.copy()

    def set_goal_state(self, state) -> None:
        """The goal of a goal-conditioned episode: the agent position of a later state."""
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.shape != (2,):
            raise ValueError(f"Two-Room goal state must be (x, y), got {state!r}")
        self.target = state.copy()

    def get_state(self) -> np.ndarray:
        return self.pos.astype(np.float32)

    def is_success(self) -> bool:
        return bool(np.linalg.norm(self.pos - self.target) < self.layout.success_radius)

    def render(self) -> np.ndarray:
        """The agent as a Gaussian dot (std 1.7 world units) over walls."""
        std = self.layout.dot_std
        gx = np.exp(-0.5 * ((self._grid - self.pos[0]) / std) ** 2)
        gy = np.exp(-0.5 * ((self._grid - self.pos[1]) / std) ** 2)
        dot = np.outer(gy, gx)  # rows = y, cols = x
        img = self._background.astype(np.float32)
        img[..., 0] += 255.0 * dot
        img[..., 1] += 200.0 * dot
        return np.clip(img, 0, 255).astype(np.uint8)

    def _obs(self) -> dict:
        return {
            "pixels": self.render(),
            "proprio": self.pos.astype(np.float32),
            "target": self.target.astype(np.float32),
        }

    def _info(self) -> dict:
        return {"success": self.is_success(), "state": self.get_state()}


class TwoRoomExpert:
    """Noisy door-then-target heuristic (the PLDM data policy).

    Heads for the door if the target is in the other room, steps through, then
    heads for the target. Noise: 0.2 rad on the heading and the step length
    scaled by N(1, 0.4) clipped to [0.2, 1.8], as in PLDM.
    """

    def __init__(
        self,
        env: TwoRoomEnv,
        rng: np.random.Generator,
        speed: float = 0.55,
        angle_noise: float = 0.2,
        length_noise: float = 0.4,
    ):
        self.env, self.rng = env, rng
        self.speed, self.angle_noise, self.length_noise = speed, angle_noise, length_noise

    def waypoint(self) -> np.ndarray:
        env, L = self.env, self.env.layout
        pos, target = env.pos, env.target
        here, there = room_of(L, pos[0]), room_of(L, target[0])
        in_band = L.wall_lo - 1.0 <= pos[0] <= L.wall_hi + 1.0
        if here != there or (in_band and not _in_door(L, pos[1])):
            near_door = abs(pos[1] - L.door_y) < L.door_half - 1.0
            side = -1.0 if here == 0 else 1.0
            if near_door and abs(pos[0] - WORLD / 2) < 6.0:
                return np.array([WORLD / 2 - side * 6.0, L.door_y])  # go through
            return np.array([WORLD / 2 + side * 5.0, L.door_y])  # approach the door
        return target

    def __call__(self) -> np.ndarray:
        delta = self.waypoint() - self.env.pos
        dist = float(np.linalg.norm(delta))
        angle = np.arctan2(delta[1], delta[0]) + self.rng.normal(0.0, self.angle_noise)
        length = np.clip(self.rng.normal(1.0, self.length_noise), 0.2, 1.8)
        # never overshoot the waypoint by more than the noise allows
        mag = min(self.speed * length, max(dist / self.env.layout.max_step, 0.05) * length)
        a = mag * np.array([np.cos(angle), np.sin(angle)])
        return np.clip(a, -1.0, 1.0).astype(np.float32)


def collect_episode(env: TwoRoomEnv, rng: np.random.Generator, max_steps: int = 100) -> dict:
    """One fixed-length expert episode; a new target (in the other room) on each arrival.

    Returns per-row arrays: pixels, action (last row NaN), proprio, state, target,
    and `reached` (1 on the rows where the expert arrived at its current target).
    """
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    expert = TwoRoomExpert(env, rng)
    rows: dict[str, list] = {
        k: [] for k in ("pixels", "action", "proprio", "state", "target", "reached")
    }

    def record(o, reached):
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())
        rows["target"].append(o["target"])
        rows["reached"].append(np.int8(reached))

    record(obs, 0)
    for _ in range(max_steps):
        a = expert()
        rows["action"].append(a)
        obs, _, _, _, info = env.step(a)
        record(obs, info["success"])
        if info["success"]:
            env.set_goal_state(env.sample_free_point(rng, 1 - room_of(env.layout, env.pos[0])))
    rows["action"].append(np.full(2, np.nan, np.float32))  # no action after the last frame
    return {k: np.stack(v) for k, v in rows.items()}

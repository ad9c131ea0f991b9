"""Two-Room: the LeWM suite's TwoRoom-v1 (stable-worldmodel), 2D navigation, in numpy.

A 224 x 224 board framed by a border of 14 and split by a vertical wall at
x = 112 (thickness 10) with one door centred at y = 49 (half-size 14). The
agent is a disc of radius 7 that collides with the walls and the border; an
action in [-1, 1]^2 moves it by 5 x action per axis. It is drawn as a red
Gaussian dot (std 7) on white, walls black, the door white; the target is not
drawn. Coordinates are board units (x = column, y = row), rendered at any image
size. Dynamics are deterministic, so a recorded action replays exactly; the
expert's noise lives in `TwoRoomExpert`. An episode ends when the agent is
within 16 of the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from ..errors import ConfigError
from .checks import checked_action, checked_render_mode, checked_state, step_info

WORLD = 224.0  # board side, in TwoRoom-v1's units (pixels of its 224 px canvas)


@dataclass(frozen=True)
class TwoRoomLayout:
    """TwoRoom-v1's geometry, in board units."""

    border: float = 14.0  # a solid frame of this width
    wall_x: float = 112.0  # centre of the vertical wall
    wall_thickness: float = 10.0
    door_y: float = 49.0  # centre of the one door (off-centre along the wall)
    door_half: float = 14.0
    agent_radius: float = 7.0
    speed: float = 5.0  # displacement per unit action, per axis
    success_radius: float = 16.0
    dot_std: float = 7.0

    @property
    def wall_lo(self) -> float:
        return self.wall_x - self.wall_thickness / 2

    @property
    def wall_hi(self) -> float:
        return self.wall_x + self.wall_thickness / 2

    @property
    def lo(self) -> float:
        """The lowest coordinate an agent's centre can take (border + radius)."""
        return self.border + self.agent_radius

    @property
    def hi(self) -> float:
        return WORLD - self.border - self.agent_radius

    def wall_boxes(self) -> tuple[tuple[float, float, float, float], ...]:
        """The two solid parts of the wall, (x0, x1, y0, y1), the door between them."""
        return (
            (self.wall_lo, self.wall_hi, self.border, self.door_y - self.door_half),
            (self.wall_lo, self.wall_hi, self.door_y + self.door_half, WORLD - self.border),
        )


def is_free(layout: TwoRoomLayout, p: np.ndarray) -> bool:
    """Whether a disc of the agent's radius centred at p touches neither border nor wall."""
    x, y = float(p[0]), float(p[1])
    if not (layout.lo <= x <= layout.hi and layout.lo <= y <= layout.hi):
        return False
    r2 = layout.agent_radius**2
    for x0, x1, y0, y1 in layout.wall_boxes():
        dx = max(x0 - x, 0.0, x - x1)
        dy = max(y0 - y, 0.0, y - y1)
        if dx * dx + dy * dy < r2:
            return False
    return True


def move(layout: TwoRoomLayout, pos: np.ndarray, action: np.ndarray, substeps: int = 8):
    """One deterministic step: pos + speed * clip(action), the disc stopped by walls.

    The displacement (at most 7.1, the disc's diameter is 14) is split into substeps;
    a blocked substep keeps whichever of its axis-aligned parts is free, so the disc
    slides along a wall instead of sticking to it.
    """
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    d = layout.speed * a / substeps
    p = np.asarray(pos, dtype=np.float64).copy()
    for _ in range(substeps):
        for step in (d, np.array([d[0], 0.0]), np.array([0.0, d[1]])):
            q = p + step
            if is_free(layout, q):
                p = q
                break
    return p


def room_of(layout: TwoRoomLayout, x: float) -> int:
    """0 for the left room, 1 for the right one (split at the wall's centre line)."""
    return 0 if x < layout.wall_x else 1


class TwoRoomEnv(gym.Env):
    """Goal-conditioned Two-Room navigation (TwoRoom-v1).

    Observation: dict(pixels=(S, S, 3) uint8, proprio=(2,) agent xy, target=(2,)).
    State (what `set_state` takes and the dataset records): the agent xy.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        image_size: int = 64,
        max_episode_steps: int = 100,
        layout=None,
        render_mode: str | None = None,
    ):
        self.render_mode = checked_render_mode(render_mode)
        if image_size < 16:
            raise ConfigError(f"image_size must be >= 16, got {image_size}")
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
        self._grid = (np.arange(s) + 0.5) * (WORLD / s)  # pixel centres in board units
        self._background = self._draw_background()
        self.pos = np.array([WORLD / 4, WORLD / 2])
        self.target = np.array([3 * WORLD / 4, WORLD / 2])
        self.steps = 0

    def sample_free_point(self, rng: np.random.Generator) -> np.ndarray:
        """A point uniform over the free board (either room) where the disc fits."""
        L = self.layout
        while True:
            p = rng.uniform(L.lo, L.hi, 2)
            if is_free(L, p):
                return p

    def _draw_background(self) -> np.ndarray:
        L, c = self.layout, self._grid
        X, Y = np.meshgrid(c, c)  # X: column (x), Y: row (y)
        solid = (X < L.border) | (X > WORLD - L.border) | (Y < L.border) | (Y > WORLD - L.border)
        for x0, x1, y0, y1 in L.wall_boxes():
            solid |= (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
        img = np.full((self.image_size, self.image_size, 3), 255, np.uint8)
        img[solid] = 0
        return img

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.pos = self.sample_free_point(self.np_random)
        self.target = self.sample_free_point(self.np_random)
        while self.is_success():  # an episode never starts at its target
            self.target = self.sample_free_point(self.np_random)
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
        truncated = self.steps >= self.max_episode_steps and not success
        return self._obs(), float(success), success, truncated, self._info()

    def set_state(self, state) -> None:
        """Place the agent at `state` = (x, y)."""
        self.pos = checked_state(state, (2,), "Two-Room", "state (x, y)")

    def set_goal_state(self, state) -> None:
        """The goal of a goal-conditioned episode: the agent position of a later state."""
        self.target = checked_state(state, (2,), "Two-Room", "goal state (x, y)")

    def get_state(self) -> np.ndarray:
        return self.pos.astype(np.float32)

    def is_success(self) -> bool:
        return bool(np.linalg.norm(self.pos - self.target) < self.layout.success_radius)

    def render(self) -> np.ndarray:
        """The agent as a red Gaussian dot (std 7 board units) over the board."""
        std = self.layout.dot_std
        gx = np.exp(-0.5 * ((self._grid - self.pos[0]) / std) ** 2)
        gy = np.exp(-0.5 * ((self._grid - self.pos[1]) / std) ** 2)
        dot = np.outer(gy, gx)  # rows = y, cols = x
        peak = dot.max()
        if peak > 0:  # as TwoRoom-v1: the brightest pixel is pure red at any image size
            dot /= peak
        img = self._background.astype(np.float32)
        img[..., 0] += (255.0 - img[..., 0]) * dot  # towards pure red (255, 0, 0)
        img[..., 1:] *= (1.0 - dot)[..., None]
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def _obs(self) -> dict:
        return {
            "pixels": self.render(),
            "proprio": self.pos.astype(np.float32),
            "target": self.target.astype(np.float32),
        }

    def _info(self) -> dict:
        success = self.is_success()
        return step_info(success, self.get_state())


class TwoRoomExpert:
    """TwoRoom-v1's noisy door-then-target heuristic.

    The unit direction to the waypoint (the door while the target is in the other room,
    then the target) plus N(0, noise^2) per axis, clipped to [-1, 1]; with probability
    `repeat` the previous action is taken again.
    """

    def __init__(
        self,
        env: TwoRoomEnv,
        rng: np.random.Generator,
        noise: float = 2.0,
        repeat: float = 0.05,
        door_reach: float = 10.5,
    ):
        self.env, self.rng, self.noise, self.repeat = env, rng, noise, repeat
        self.door_reach = door_reach
        self.last: np.ndarray | None = None

    def waypoint(self) -> np.ndarray:
        """The target if it is in the agent's room (or once the agent is within
        `door_reach` of the door's centre), else the door's centre."""
        env, L = self.env, self.env.layout
        door = np.array([L.wall_x, L.door_y])
        same_room = room_of(L, env.pos[0]) == room_of(L, env.target[0])
        if same_room or np.linalg.norm(door - env.pos) <= self.door_reach:
            return env.target
        return door

    def __call__(self) -> np.ndarray:
        if self.last is not None and self.rng.random() < self.repeat:
            return self.last
        delta = self.waypoint() - self.env.pos
        norm = float(np.linalg.norm(delta))
        direction = delta / norm if norm > 1e-9 else np.zeros(2)
        a = np.clip(direction + self.rng.normal(0.0, self.noise, 2), -1.0, 1.0)
        self.last = a.astype(np.float32)
        return self.last


def collect_episode(env: TwoRoomEnv, rng: np.random.Generator, max_steps: int = 100) -> dict:
    """One expert episode from a random start to a random target: it ends on arrival
    (within 16) or after `max_steps` steps, so lengths vary.

    Returns per-row arrays: pixels, action (last row NaN), proprio, state, pos_agent
    (stable-worldmodel's name for the agent position), target, and `reached`
    (1 on the row where the agent arrived).
    """
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    expert = TwoRoomExpert(env, rng)
    names = ("pixels", "action", "proprio", "state", "pos_agent", "target", "reached")
    rows: dict[str, list] = {k: [] for k in names}

    def record(o, reached):
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())
        rows["pos_agent"].append(env.get_state())
        rows["target"].append(o["target"])
        rows["reached"].append(np.int8(reached))

    record(obs, env.is_success())
    for _ in range(max_steps):
        if env.is_success():
            break
        a = expert()
        rows["action"].append(a)
        obs, _, terminated, _, _ = env.step(a)
        record(obs, terminated)
    rows["action"].append(np.full(2, np.nan, np.float32))  # no action after the last frame
    return {k: np.stack(v) for k, v in rows.items()}

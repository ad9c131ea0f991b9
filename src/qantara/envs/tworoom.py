"""Two-Room: the LeWM suite's TwoRoom-v1 (stable-worldmodel), 2D navigation, in numpy.

A 224 x 224 board framed by a border of 14 and split by a vertical wall at
x = 112 (thickness 10) with one door centred at y = 49 (half-size 14). The
agent is a disc of radius 7; an action in [-1, 1]^2 moves it by 5 x action per
axis. Coordinates are board units = pixels of the 224 px canvas (x = column,
y = row). An episode ends when the agent is within 16 of the target.

The dynamics and the look are the benchmark's, rule for rule (float32, as its
torch code computes), including two rules that look odd but made the paper's
data (docs/deviations.md):
- the door is tested on the destination centre's y only, widened by 1.75, so
  the centre passes anywhere in y in [33.25, 64.75] and the disc may overlap
  the wall; a step that ends in the wall's x-band outside that y-range is put
  back at x = 99.5 or 124.5, by the side the step started on (its centre's
  side of x = 112);
- borders clamp the centre to [21, 203] per axis.
The picture is drawn at 224 px exactly as the benchmark draws it (walls as an
11-px stripe, the border as 4-px lines with white outside, the agent a red
Gaussian dot of std 7, alpha-blended and truncated to uint8), then resized to
the requested size with PIL's bilinear filter, as its pipeline resizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from ..errors import ConfigError
from .checks import (
    checked_action,
    checked_render_mode,
    checked_state,
    pipeline_resize,
    step_info,
)

WORLD = 224.0  # board side, in TwoRoom-v1's units (pixels of its 224 px canvas)
CANVAS = 224  # the benchmark draws at this size, then resizes


@dataclass(frozen=True)
class TwoRoomLayout:
    """TwoRoom-v1's geometry, in board units."""

    border: float = 14.0
    wall_x: float = 112.0  # centre of the vertical wall
    wall_thickness: int = 10
    door_y: float = 49.0  # centre of the one door (off-centre along the wall)
    door_half: float = 14.0
    door_margin: float = 1.75  # the door test widens the opening by this much
    agent_radius: float = 7.0
    speed: float = 5.0  # displacement per unit action, per axis
    success_radius: float = 16.0
    dot_std: float = 7.0
    border_line: int = 4  # the border is drawn as lines this wide

    @property
    def wall_lo(self) -> float:
        """The wall's left face (the benchmark halves the thickness in integers)."""
        return self.wall_x - self.wall_thickness // 2

    @property
    def wall_hi(self) -> float:
        return self.wall_x + self.wall_thickness // 2

    @property
    def lo(self) -> float:
        """The lowest coordinate an agent's centre can take (border + radius)."""
        return self.border + self.agent_radius

    @property
    def hi(self) -> float:
        return WORLD - self.border - self.agent_radius

    def in_door(self, y: float) -> bool:
        """The benchmark's door test: the centre's y against the widened opening."""
        lo = self.door_y - self.door_half - self.door_margin
        return lo <= y <= self.door_y + self.door_half + self.door_margin


def move(layout: TwoRoomLayout, pos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """One deterministic step, in float32 as the benchmark: pos + speed * clip(action),
    the centre clamped to the board, then the wall rule (module docstring)."""
    L = layout
    a = np.clip(np.asarray(action, np.float32), np.float32(-1), np.float32(1))
    p1 = np.asarray(pos, np.float32)
    p2 = p1 + a * np.float32(L.speed)
    x = min(max(float(p2[0]), L.lo), L.hi)
    y = min(max(float(p2[1]), L.lo), L.hi)
    if float(p1[0]) < L.wall_x:  # started on the left of the wall's centre line
        if x > L.wall_lo - L.agent_radius and not L.in_door(y):
            x = L.wall_lo - L.agent_radius - 0.5
    elif x < L.wall_hi + L.agent_radius and not L.in_door(y):
        x = L.wall_hi + L.agent_radius + 0.5
    return np.array([x, y], np.float32)


def in_wall_band(layout: TwoRoomLayout, x: float) -> bool:
    """Whether a centre at this x overlaps the wall (where the benchmark never starts one)."""
    return layout.wall_lo - layout.agent_radius <= x <= layout.wall_hi + layout.agent_radius


def room_of(layout: TwoRoomLayout, x: float) -> int:
    """0 for the left room, 1 for the right one (split at the wall's centre line)."""
    return 0 if x < layout.wall_x else 1


def draw_background(layout: TwoRoomLayout) -> np.ndarray:
    """The 224 px board without the agent: white, the wall stripe black but for the door
    rows, the border as black lines just inside the 14-px frame (white outside)."""
    L, n = layout, CANVAS
    g = np.arange(n, dtype=np.float32)
    half = L.wall_thickness // 2
    stripe = (g >= L.wall_x - half) & (g <= L.wall_x + half)  # columns
    door = (g >= L.door_y - L.door_half) & (g <= L.door_y + L.door_half)  # rows
    wall = stripe[None, :] & ~door[:, None]
    b, t = int(L.border), L.border_line
    wall[:, b - t : b] = True
    wall[:, n - b : n - b + t] = True
    wall[b - t : b, :] = True
    wall[n - b : n - b + t, :] = True
    img = np.full((n, n, 3), 255, np.uint8)
    img[wall] = 0
    return img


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
        self._grid = np.arange(CANVAS, dtype=np.float32)  # pixel coordinates, as the benchmark
        self._background = draw_background(self.layout)
        self.pos = np.array([60.0, 112.0], np.float32)  # the benchmark's initial values
        self.target = np.array([164.0, 112.0], np.float32)
        self.steps = 0

    def sample_start(self, rng: np.random.Generator) -> np.ndarray:
        """The benchmark's start rule: uniform over [14, 209]^2, never in the wall's band."""
        L = self.layout
        while True:
            p = rng.uniform(L.border, WORLD - L.border - 1, 2).astype(np.float32)
            if not in_wall_band(L, float(p[0])):
                return p

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        L = self.layout
        self.pos = self.sample_start(self.np_random)
        self.target = self.np_random.uniform(L.border, WORLD - L.border - 1, 2).astype(np.float32)
        while self.is_success():  # an episode never starts at its target
            self.target = self.sample_start(self.np_random)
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
        self.pos = checked_state(state, (2,), "Two-Room", "state (x, y)").astype(np.float32)

    def set_goal_state(self, state) -> None:
        """The goal of a goal-conditioned episode: the agent position of a later state."""
        goal = checked_state(state, (2,), "Two-Room", "goal state (x, y)")
        self.target = goal.astype(np.float32)

    def get_state(self) -> np.ndarray:
        return self.pos.astype(np.float32)

    def is_success(self) -> bool:
        d = np.linalg.norm(self.pos.astype(np.float32) - self.target.astype(np.float32))
        return bool(float(d) < self.layout.success_radius)

    def render_canvas(self) -> np.ndarray:
        """The 224 px frame: the agent's dot blended over the board (the target not drawn)."""
        std = np.float32(self.layout.dot_std)
        dx = self._grid - np.float32(self.pos[0])
        dy = self._grid - np.float32(self.pos[1])
        dot = np.exp(-(dy[:, None] ** 2 + dx[None, :] ** 2) / (np.float32(2) * std * std))
        peak = dot.max()
        if peak > 0:  # the brightest pixel is pure red wherever the agent is
            dot = dot / peak
        a = np.clip(dot, 0, 1)[..., None]
        red = np.array([255, 0, 0], np.float32)
        out = self._background.astype(np.float32) * (np.float32(1) - a) + red * a
        return out.astype(np.uint8)  # truncation, as torch's .to(uint8)

    def render(self) -> np.ndarray:
        return pipeline_resize(self.render_canvas(), self.image_size)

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


def far_target(
    layout: TwoRoomLayout, agent: np.ndarray, rng: np.random.Generator, min_steps: int = 25
) -> np.ndarray:
    """stable-worldmodel's target rule of 1-13 February 2026, the one that reproduces the
    paper's data (92 steps an episode on average): uniform over [14, 209]^2, in the other
    room, outside the wall's band, and at least `min_steps` steps of path through the
    door's centre ((|agent - door| + |door - target|) / speed)."""
    L, door = layout, np.array([layout.wall_x, layout.door_y])
    for _ in range(100_000):
        t = rng.uniform(L.border, WORLD - L.border - 1, 2).astype(np.float32)
        if room_of(L, float(t[0])) == room_of(L, float(agent[0])) or in_wall_band(L, float(t[0])):
            continue
        path = np.linalg.norm(agent - door) + np.linalg.norm(door - t)
        if path / L.speed >= min_steps:
            return t
    raise ConfigError(f"no target {min_steps} steps from {agent} in the other room")


POLICIES = ("expert", "uniform")


def collect_episode(
    env: TwoRoomEnv, rng: np.random.Generator, max_steps: int = 100, policy: str = "expert"
) -> dict:
    """One expert episode: it ends on arrival (within 16) or after `max_steps` steps, so
    lengths vary. `expert` (default): the target by `far_target`, in the other room at
    least 25 steps of path away (the paper's data); `uniform`: the target uniform over the
    board, as stable-worldmodel samples it today (half the episodes never cross the door).

    Returns per-row arrays: pixels, action (last row NaN), proprio, state, pos_agent
    (stable-worldmodel's name for the agent position), target, and `reached`
    (1 on the row where the agent arrived).
    """
    if policy not in POLICIES:
        raise ConfigError(f"Two-Room policy must be one of {POLICIES}, got {policy!r}")
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    if policy == "expert":
        env.set_goal_state(far_target(env.layout, env.get_state(), rng))
        obs = env._obs()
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

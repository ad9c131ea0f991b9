"""Push-T with DINO-WM semantics, written directly on pymunk 7.

Why not wrap gym-pusht: it takes absolute actions, fixes the goal and breaks on
pymunk 7. The physics here is the benchmark's (stable-worldmodel's PushT), rule
for rule, odd rules included (docs/deviations.md):
- a kinematic agent disc (radius 15) under a PD controller toward
  position + 100 x action, at 10 Hz with 10 substeps; the PD arithmetic runs in
  float32 when the action is float32 (NumPy 2 keeps float32 beside Python floats);
- one physics space per episode: velocities and contact caches carry across steps;
- the target is not clipped, the agent not kept on the board, the block not
  pushed back inside the walls (an agent can leave the board);
- setting a state runs one physics step (so an agent velocity in it moves the agent);
- frictionless contacts (the references write `friction` on Bodies, which have
  no such property) and a T inertia that counts the bar twice (3000 for mass 1).

State (7-D): agent x, y, block x, y, block angle mod 2 pi, agent vx, vy.
Tasks: `pusht` (goal = a later state; success = agent and block xy within 20
of the goal and block angle within pi/9) and `pusht-fixed` (the classic fixed
pose (256, 256, pi/4), success = coverage > 0.95). The look is the benchmark's
(pusht_draw.py): the fixed goal pose drawn in green under the block.
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pymunk
from pymunk.vec2d import Vec2d

from ..errors import ConfigError
from .checks import (
    checked_action,
    checked_render_mode,
    checked_state,
    pipeline_resize,
    step_info,
    wrap_angle,
)

BOARD = 512.0
AGENT_RADIUS = 15.0  # 0.375 x the agent's scale 40
SCALE, LENGTH = 30.0, 4.0  # T: a 120 x 30 bar over a 30 x 90 stem
FIXED_GOAL = np.array([256.0, 256.0, np.pi / 4])
K_P, K_V = 100, 20
DT = 0.01
SUBSTEPS = 10  # 10 Hz control
WALL_RADIUS = 2.0
ACTION_SCALE = 100
POS_TOL, ANGLE_TOL, COVERAGE_TOL = 20.0, np.pi / 9, 0.95


def tee_polygons() -> list[list[tuple[float, float]]]:
    """The T's two boxes in body coordinates (as gym-pusht / DINO-WM)."""
    s, L = SCALE, LENGTH
    bar = [(-L * s / 2, s), (L * s / 2, s), (L * s / 2, 0), (-L * s / 2, 0)]
    stem = [(-s / 2, s), (-s / 2, L * s), (s / 2, L * s), (s / 2, s)]
    return [bar, stem]


def tee_world(x: float, y: float, angle: float) -> list[np.ndarray]:
    """The T's polygons placed at body position (x, y) and angle (about the body origin)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    return [np.asarray(p) @ R.T + (x, y) for p in tee_polygons()]


@functools.cache
def _outline_body() -> np.ndarray:
    """The T's outline (the union of its two boxes), counter-clockwise, body coordinates."""
    from shapely.geometry import Polygon
    from shapely.geometry.polygon import orient
    from shapely.ops import unary_union

    union = orient(unary_union([Polygon(p) for p in tee_polygons()]), sign=1.0)
    return np.asarray(union.exterior.coords)[:-1]


def tee_outline(x: float, y: float, angle: float) -> np.ndarray:
    """The T's 8 outer vertices at a pose, counter-clockwise: its outer faces, shoulders
    included, are the edges between consecutive vertices (inner edges are not among them)."""
    c, s = np.cos(angle), np.sin(angle)
    return _outline_body() @ np.array([[c, -s], [s, c]]).T + (x, y)


def coverage(block_pose, goal_pose=FIXED_GOAL) -> float:
    """Intersection area of the block with the goal T over the goal's area."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    blk = unary_union([Polygon(p) for p in tee_world(*block_pose)])
    goal = unary_union([Polygon(p) for p in tee_world(*goal_pose)])
    return float(blk.intersection(goal).area / goal.area)


class PushTEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        image_size: int = 64,
        task: str = "pusht",
        draw_goal: bool = True,
        render_pixels: bool = True,
        render_mode: str | None = None,
    ):
        self.render_mode = checked_render_mode(render_mode)
        if task not in ("pusht", "pusht-fixed"):
            raise ConfigError(f"task must be 'pusht' or 'pusht-fixed', got {task!r}")
        self.image_size, self.task, self.draw_goal = int(image_size), task, draw_goal
        self.render_pixels = render_pixels  # False: observations carry blank frames (planning)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        s = self.image_size
        self.observation_space = gym.spaces.Dict(
            pixels=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            proprio=gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
        )
        self._build(np.array([256.0, 400.0, 400.0, 100.0, 0.0]))  # the benchmark's defaults
        self.goal = np.concatenate([FIXED_GOAL[:2], FIXED_GOAL[:2], FIXED_GOAL[2:]])

    def _build(self, pose) -> None:
        """A new space as the benchmark builds it, in its order (walls, agent, block: the
        order pymunk draws them in), bodies placed at `pose` (agent xy, block xy, angle)."""
        from .pusht_draw import AGENT_COLOR, BLOCK_COLOR, WALL_COLOR

        self.space = pymunk.Space()
        self.space.gravity = (0, 0)
        self.space.damping = 0  # all velocity lost each second: the block stops unpushed
        corners = [((5, 506), (5, 5)), ((5, 5), (506, 5)), ((506, 5), (506, 506))]
        corners.append(((5, 506), (506, 506)))
        walls = [pymunk.Segment(self.space.static_body, a, b, WALL_RADIUS) for a, b in corners]
        for w in walls:
            w.color = WALL_COLOR
        self.space.add(*walls)
        self.agent = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.agent.position = (float(pose[0]), float(pose[1]))
        disc = pymunk.Circle(self.agent, AGENT_RADIUS)
        disc.color = AGENT_COLOR
        self.space.add(self.agent, disc)
        bar, stem = tee_polygons()
        inertia = 2 * pymunk.moment_for_poly(1, vertices=bar)  # the reference's bar, twice
        self.block = pymunk.Body(1, inertia)
        shapes = [pymunk.Poly(self.block, p) for p in (bar, stem)]
        for shape in shapes:
            shape.color = BLOCK_COLOR
        self.block.center_of_gravity = (
            shapes[0].center_of_gravity + shapes[1].center_of_gravity
        ) / 2
        self.block.position = (float(pose[2]), float(pose[3]))
        self.block.angle = float(pose[4])
        self.space.add(self.block, *shapes)

    # -- state ------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        a, b = self.agent, self.block
        obs = tuple(a.position) + tuple(b.position) + (b.angle % (2 * np.pi),)
        return np.array(obs + tuple(a.velocity), np.float64)

    def set_state(self, state) -> None:
        """The benchmark's state setting: agent velocity (zero for a 5-D state), agent
        position, block angle and position, then one physics step in the current space."""
        state = checked_state(
            state, (5, 7), "Push-T", "state (agent xy, block xy, angle, agent velocity)"
        ).tolist()
        self.agent.velocity = tuple(state[5:7]) if len(state) == 7 else (0.0, 0.0)
        self.agent.position = tuple(state[:2])
        self.block.angle = state[4]
        self.block.position = tuple(state[2:4])
        self.space.step(DT)

    def set_goal_state(self, state) -> None:
        """Goal = agent xy, block xy, block angle of a (later) state."""
        state = checked_state(state, (5, 7), "Push-T", "goal state")
        self.goal = state[:5]

    def is_success(self) -> bool:
        s = self.get_state()
        if self.task == "pusht-fixed":
            return coverage(s[2:5]) > COVERAGE_TOL
        return self._solved(s)

    # -- gymnasium API ----------------------------------------------------
    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """A start: the whole T on the board away from its edges, the agent off the T,
        coverage of the fixed goal below the success level, at rest."""
        while True:
            state = np.array(
                [
                    rng.uniform(50, 450),
                    rng.uniform(50, 450),
                    rng.uniform(100, 400),
                    rng.uniform(100, 400),
                    rng.uniform(-np.pi, np.pi),
                    0.0,
                    0.0,
                ]
            )
            pts = np.concatenate(tee_world(*state[2:5]))
            if (
                pts.min() > 40
                and pts.max() < BOARD - 40
                and coverage(state[2:5]) < COVERAGE_TOL
                and not self._touches(state)
            ):
                return state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """As the benchmark resets: a new space, the goal state set (one physics step),
        then the start state set (another). Without options both are sampled, the goal
        resampled until the start does not already satisfy it."""
        super().reset(seed=seed)
        options = options or {}
        start = options.get("state")
        if start is None:
            start = self.sample_state(self.np_random)
        start = checked_state(start, (5, 7), "Push-T", "state")
        goal = options.get("goal_state")
        while goal is None:
            goal = self.sample_state(self.np_random)
            self.goal = goal[:5]
            if self.task == "pusht" and self._solved(start):
                goal = None
        self._build(start)
        self.set_state(goal)
        self.set_goal_state(goal)
        if self.task == "pusht-fixed":
            self.goal = np.concatenate([FIXED_GOAL[:2], FIXED_GOAL])
        self.set_state(start)
        return self._obs(), self._info()

    def _solved(self, state) -> bool:
        """The `pusht` task's test of `state` against the goal (agent + block xy, angle)."""
        pos_err = np.linalg.norm(np.asarray(state[:4]) - self.goal[:4])
        return bool(pos_err < POS_TOL and abs(wrap_angle(state[4] - self.goal[4])) < ANGLE_TOL)

    def step(self, action):
        a = checked_action(action, 2, "Push-T").astype(np.float32)
        target = self.agent.position + a * ACTION_SCALE
        for _ in range(SUBSTEPS):  # PD control, then physics, as the benchmark orders them
            acc = K_P * (target - self.agent.position) + K_V * (Vec2d(0, 0) - self.agent.velocity)
            self.agent.velocity += acc * DT
            self.space.step(DT)
        info = self._info()
        success = info["success"]
        return self._obs(), float(success), success, False, info

    @staticmethod
    def _touches(state) -> bool:
        from shapely.geometry import Point, Polygon

        agent = Point(state[0], state[1]).buffer(AGENT_RADIUS)
        return any(agent.intersects(Polygon(p)) for p in tee_world(*state[2:5]))

    def render_canvas(self) -> np.ndarray:
        """The benchmark's 224 px frame."""
        from .pusht_draw import draw_canvas

        return draw_canvas(self.space, self.block, FIXED_GOAL if self.draw_goal else None)

    def render(self) -> np.ndarray:
        return pipeline_resize(self.render_canvas(), self.image_size)

    def _obs(self) -> dict:
        s = self.get_state()
        S = self.image_size
        px = self.render() if self.render_pixels else np.zeros((S, S, 3), np.uint8)
        return {"pixels": px, "proprio": s[[0, 1, 5, 6]].astype(np.float32)}

    def _info(self) -> dict:
        return step_info(self.is_success(), self.get_state())


def goal_subsets(start_states, goal_states) -> dict:
    """Episodes whose goal needs the block moved (>= 20 px or >= 20 degrees from the
    start): the Push-T goals that ask for a push, not just an agent move."""
    start, goal = np.asarray(start_states), np.asarray(goal_states)
    move = np.linalg.norm(goal[:, 2:4] - start[:, 2:4], axis=1)
    turn = np.degrees(np.abs(wrap_angle(goal[:, 4] - start[:, 4])))
    return {"block_must_move": (move >= 20.0) | (turn >= 20.0)}

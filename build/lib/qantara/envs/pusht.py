"""Push-T with DINO-WM semantics, written directly on pymunk.

Why not wrap gym-pusht: it takes absolute actions, renders at 512 px and
resizes (3.7 ms a frame at any size), fixes the goal, and breaks on pymunk 7.
Here the same physics (kinematic-velocity agent disc under a PD controller at
10 Hz with 10 substeps, a T of two boxes, damping 0 so the block stops when not
pushed) takes relative actions in [-1, 1] x 100 px, keeps the agent on the
board, and draws straight at the requested size.

State (7-D): agent x, y, block x, y, block angle, agent vx, vy.
Tasks: `pusht` (goal = a later dataset state; success = agent and block xy
within 20 of the goal and block angle within pi/9) and `pusht-fixed` (the
classic fixed pose (256, 256, pi/4), success = coverage > 0.95).
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pymunk
from PIL import Image, ImageDraw

from ..errors import ConfigError
from .checks import checked_action, checked_render_mode, checked_state, step_info, wrap_angle

BOARD = 512.0
AGENT_RADIUS = 15.0
SCALE, LENGTH = 30.0, 4.0  # T: a 120 x 30 bar over a 30 x 90 stem
FIXED_GOAL = np.array([256.0, 256.0, np.pi / 4])
K_P, K_V = 100.0, 20.0
WALL_RADIUS = 2.0
INNER = (5.0 + WALL_RADIUS, 506.0 - WALL_RADIUS)  # the walls' inner faces
ACTION_SCALE = 100.0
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
        self._build()
        self.goal = np.concatenate([FIXED_GOAL[:2], FIXED_GOAL[:2], FIXED_GOAL[2:]])

    def _build(self) -> None:
        """The benchmark's physics (gym-pusht / DINO-WM / stable-worldmodel), bug for bug:
        every shape keeps pymunk's default friction 0 (the references set `friction` on
        the Body, which has no such property), the T's moment of inertia counts the bar
        twice (3000 for mass 1), and the walls are radius-2 segments."""
        self.space = pymunk.Space()
        self.space.gravity = (0, 0)
        self.space.damping = 0.0  # all velocity lost each second: the block stops unpushed
        corners = [(5, 506), (5, 5), (506, 5), (506, 506)]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            self.space.add(pymunk.Segment(self.space.static_body, a, b, WALL_RADIUS))
        self.agent = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.space.add(self.agent, pymunk.Circle(self.agent, AGENT_RADIUS))
        bar, stem = tee_polygons()
        mass = 1.0
        inertia = 2 * pymunk.moment_for_poly(mass, bar)  # the reference's bar, twice
        self.block = pymunk.Body(mass, inertia)
        shapes = [pymunk.Poly(self.block, p) for p in (bar, stem)]
        self.block.center_of_gravity = tuple(
            (np.asarray(shapes[0].center_of_gravity) + shapes[1].center_of_gravity) / 2
        )
        self.space.add(self.block, *shapes)

    # -- state ------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        a, b = self.agent, self.block
        return np.array(
            [
                a.position.x,
                a.position.y,
                b.position.x,
                b.position.y,
                b.angle % (2 * np.pi),
                a.velocity.x,
                a.velocity.y,
            ],
            np.float64,
        )

    def set_state(self, state) -> None:
        state = checked_state(
            state, (5, 7), "Push-T", "state (agent xy, block xy, angle, agent velocity)"
        )
        self._build()  # a fresh space: no contact memory from before
        self.agent.position = tuple(state[:2])
        self.agent.velocity = tuple(state[5:7]) if len(state) == 7 else (0, 0)
        self.block.angle = float(state[4])
        self.block.position = tuple(state[2:4])
        self.space.reindex_shapes_for_body(self.agent)
        self.space.reindex_shapes_for_body(self.block)

    def set_goal_state(self, state) -> None:
        """Goal = agent xy, block xy, block angle of a (later) state."""
        state = checked_state(state, (5, 7), "Push-T", "goal state")
        self.goal = state[:5]

    def is_success(self) -> bool:
        s = self.get_state()
        if self.task == "pusht-fixed":
            return coverage(s[2:5]) > COVERAGE_TOL
        pos_err = np.linalg.norm(s[:4] - self.goal[:4])
        return bool(pos_err < POS_TOL and abs(wrap_angle(s[4] - self.goal[4])) < ANGLE_TOL)

    # -- gymnasium API ----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        while True:  # a start with the whole T on the board and the agent off it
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
                break
        self.set_state(state)
        if self.task == "pusht-fixed":
            self.goal = np.concatenate([FIXED_GOAL[:2], FIXED_GOAL])
        else:
            self.goal = state[:5].copy()
        if options and "state" in options:
            self.set_state(options["state"])
        if options and "goal_state" in options:
            self.set_goal_state(options["goal_state"])
        return self._obs(), self._info()

    def step(self, action):
        a = checked_action(action, 2, "Push-T")
        # start from a fresh space holding exactly get_state(): a step is then a pure
        # function of (state, action), so recorded actions replay exactly from a
        # recorded state (pymunk's contact cache would otherwise be hidden state)
        self.set_state(self.get_state())
        target = np.asarray(self.agent.position) + np.clip(a, -1, 1) * ACTION_SCALE
        target = np.clip(target, AGENT_RADIUS, BOARD - AGENT_RADIUS)
        dt = 0.01
        for _ in range(10):  # 10 Hz control, 10 physics substeps
            acc = K_P * (target - np.asarray(self.agent.position)) - K_V * np.asarray(
                self.agent.velocity
            )
            self.agent.velocity = tuple(np.asarray(self.agent.velocity) + acc * dt)
            self.space.step(dt)
            p = np.asarray(self.agent.position)
            q = np.clip(p, AGENT_RADIUS, BOARD - AGENT_RADIUS)  # keep the agent on the board
            if not np.array_equal(p, q):
                self.agent.position = tuple(q)
                self.agent.velocity = (0.0, 0.0)
            self._keep_block_on_board()
        info = self._info()
        return self._obs(), float(info["success"]), False, False, info

    @staticmethod
    def _touches(state) -> bool:
        from shapely.geometry import Point, Polygon

        agent = Point(state[0], state[1]).buffer(AGENT_RADIUS)
        return any(agent.intersects(Polygon(p)) for p in tee_world(*state[2:5]))

    def _keep_block_on_board(self) -> None:
        """A block squeezed between the (kinematic) agent and a wall can be forced through
        it; push it back so every vertex stays inside the walls."""
        b = self.block
        pts = np.concatenate(tee_world(b.position.x, b.position.y, b.angle))
        lo, hi = pts.min(0), pts.max(0)
        shift = np.maximum(INNER[0] - lo, 0) - np.maximum(hi - INNER[1], 0)
        if shift.any():
            b.position = tuple(np.asarray(b.position) + shift)
            b.velocity = (0.0, 0.0)
            self.space.reindex_shapes_for_body(b)

    def render(self) -> np.ndarray:
        S = self.image_size
        ss = 4 if S <= 128 else 2  # draw supersampled, then box-filter down
        W = S * ss
        k = W / BOARD
        img = Image.new("RGB", (W, W), (255, 255, 255))
        d = ImageDraw.Draw(img)
        if self.draw_goal:
            for poly in tee_world(*FIXED_GOAL):
                d.polygon([tuple(p * k) for p in poly], fill=(144, 238, 144))
        s = self.get_state()
        for poly in tee_world(s[2], s[3], s[4]):
            d.polygon([tuple(p * k) for p in poly], fill=(119, 136, 153))
        r = AGENT_RADIUS * k
        d.ellipse([s[0] * k - r, s[1] * k - r, s[0] * k + r, s[1] * k + r], fill=(65, 105, 225))
        return np.asarray(img.reduce(ss))

    def _obs(self) -> dict:
        s = self.get_state()
        S = self.image_size
        px = self.render() if self.render_pixels else np.zeros((S, S, 3), np.uint8)
        return {"pixels": px, "proprio": s[[0, 1, 5, 6]].astype(np.float32)}

    def _info(self) -> dict:
        return step_info(self.is_success(), self.get_state())


# -- collectors -------------------------------------------------------------------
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
    from .pusht_expert import FixedGoalExpert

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

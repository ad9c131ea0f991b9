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

import gymnasium as gym
import numpy as np
import pymunk
from PIL import Image, ImageDraw

from .checks import checked_action, wrap_angle

BOARD = 512.0
AGENT_RADIUS = 15.0
SCALE, LENGTH = 30.0, 4.0  # T: a 120 x 30 bar over a 30 x 90 stem
FIXED_GOAL = np.array([256.0, 256.0, np.pi / 4])
K_P, K_V = 100.0, 20.0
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


def coverage(block_pose, goal_pose=FIXED_GOAL) -> float:
    """Intersection area of the block with the goal T over the goal's area."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union

    blk = unary_union([Polygon(p) for p in tee_world(*block_pose)])
    goal = unary_union([Polygon(p) for p in tee_world(*goal_pose)])
    return float(blk.intersection(goal).area / goal.area)


class PushTEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, image_size: int = 64, task: str = "pusht", draw_goal: bool = True):
        if task not in ("pusht", "pusht-fixed"):
            raise ValueError(f"task must be 'pusht' or 'pusht-fixed', got {task!r}")
        self.image_size, self.task, self.draw_goal = int(image_size), task, draw_goal
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        s = self.image_size
        self.observation_space = gym.spaces.Dict(
            pixels=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            proprio=gym.spaces.Box(-np.inf, np.inf, (4,), np.float32),
        )
        self._build()
        self.goal = np.concatenate([FIXED_GOAL[:2], FIXED_GOAL[:2], FIXED_GOAL[2:]])

    def _build(self) -> None:
        self.space = pymunk.Space()
        self.space.gravity = (0, 0)
        self.space.damping = 0.0  # all velocity lost each second: the block stops unpushed
        # walls with inner faces at 5 and 506, thick so a squeezed block cannot tunnel out
        r = 30.0
        lo, hi = 5 - r, 506 + r
        walls = [
            ((lo, lo), (lo, hi)),
            ((lo, lo), (hi, lo)),
            ((hi, lo), (hi, hi)),
            ((lo, hi), (hi, hi)),
        ]
        for a, b in walls:
            seg = pymunk.Segment(self.space.static_body, a, b, r)
            seg.friction = 1.0
            self.space.add(seg)
        self.agent = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        circle = pymunk.Circle(self.agent, AGENT_RADIUS)
        circle.friction = 1.0
        self.space.add(self.agent, circle)
        polys = tee_polygons()
        mass = 1.0
        inertia = sum(pymunk.moment_for_poly(mass / 2, p) for p in polys)
        self.block = pymunk.Body(mass, inertia)
        shapes = [pymunk.Poly(self.block, p) for p in polys]
        for sh in shapes:
            sh.friction = 1.0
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
        state = np.asarray(state, np.float64).reshape(-1)
        if state.shape not in ((5,), (7,)) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"Push-T state must be 7 finite numbers (agent xy, block xy, "
                f"angle, agent velocity), got {state!r}"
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
        state = np.asarray(state, np.float64).reshape(-1)
        if state.shape[0] < 5:
            raise ValueError(f"Push-T goal state needs 5 numbers, got {state!r}")
        self.goal = state[:5].copy()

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
        shift = np.maximum(5.0 - lo, 0) - np.maximum(hi - 506.0, 0)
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
        return {"pixels": self.render(), "proprio": s[[0, 1, 5, 6]].astype(np.float32)}

    def _info(self) -> dict:
        return {"success": self.is_success(), "state": self.get_state()}


# -- collectors -------------------------------------------------------------------
def _block_cog(env: PushTEnv) -> np.ndarray:
    return np.asarray(env.block.local_to_world(env.block.center_of_gravity))


def weak_action(env: PushTEnv, rng: np.random.Generator, waypoint: np.ndarray) -> np.ndarray:
    delta = (waypoint - np.asarray(env.agent.position)) / ACTION_SCALE
    return np.clip(delta + rng.normal(0, 0.1, 2), -1, 1)


class GoalPusher:
    """Goal-directed pushes: pick a contact point on the T's edge, approach it from
    outside, push through it toward a sampled pose."""

    def __init__(self, env: PushTEnv, rng: np.random.Generator):
        self.env, self.rng = env, rng
        self.new_push()

    def new_push(self) -> None:
        env, rng = self.env, self.rng
        polys = tee_world(*env.get_state()[2:5])
        poly = polys[rng.integers(2)]
        i = rng.integers(4)
        t = rng.uniform(0.2, 0.8)
        a, b = poly[i], poly[(i + 1) % 4]
        edge = b - a
        normal = np.array([edge[1], -edge[0]]) / (np.linalg.norm(edge) + 1e-9)
        mid = a + t * edge
        centre = np.mean(np.concatenate(polys), 0)
        if np.dot(mid - centre, normal) < 0:
            normal = -normal  # outward
        self.contact = mid
        self.approach = mid + normal * (AGENT_RADIUS + 25)
        self.direction = -normal  # push inward, through the contact point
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


def collect_episode(
    env: PushTEnv,
    rng: np.random.Generator,
    max_steps: int = 200,
    goal_directed_fraction: float = 0.5,
) -> dict:
    """One episode of the weak collector or (with probability goal_directed_fraction)
    the goal-directed one; `collector` records which (0 weak, 1 goal-directed)."""
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    directed = rng.random() < goal_directed_fraction
    pusher = GoalPusher(env, rng) if directed else None
    waypoint, hold = None, 0
    rows: dict[str, list] = {k: [] for k in ("pixels", "action", "proprio", "state")}

    def record(o):
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())

    record(obs)
    for _ in range(max_steps):
        if directed:
            a = pusher()
        else:
            if hold <= 0:  # a random point near the block: pushes it about
                waypoint = np.clip(_block_cog(env) + rng.normal(0, 50, 2), 40, BOARD - 40)
                hold = int(rng.integers(3, 8))
            hold -= 1
            a = weak_action(env, rng, waypoint)
        rows["action"].append(a.astype(np.float32))
        obs, *_ = env.step(a)
        record(obs)
    rows["action"].append(np.full(2, np.nan, np.float32))
    out = {k: np.stack(v) for k, v in rows.items()}
    out["collector"] = np.full(len(out["action"]), int(directed), np.int8)
    return out

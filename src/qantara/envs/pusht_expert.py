"""A scripted Push-T expert that pushes the T to the drawn goal pose (256, 256, pi/4).

DINO-WM's Push-T data are human demonstrations heading for the goal drawn on the
canvas: that is what lets a goal-blind policy read where to go off the picture.
No such demonstrator can be downloaded here, so this one plans with the env's own
physics as its model (a fresh space set to the current state; the block's own
velocity, not in the state, is ~0 between steps as damping 0 stops it): every few
steps it simulates a set of candidate pushes (a contact point on an outer face
of the T, a direction near the inward normal, a length) from the current state
and keeps the one that leaves the T's outline closest to the goal's. It then
walks around the block to the contact point and pushes. The pace is kept near
the human demos' (action std ~0.2 per axis, in units of 100 px), and a little
action noise is added.
"""

from __future__ import annotations

import numpy as np

from .checks import wrap_angle
from .pusht import ACTION_SCALE, AGENT_RADIUS, FIXED_GOAL, PushTEnv, tee_outline


def keypoint_error(pose, goal=FIXED_GOAL) -> float:
    """Mean distance between the T outline's vertices at `pose` and at `goal` (px)."""
    return float(np.linalg.norm(tee_outline(*pose) - tee_outline(*goal), axis=1).mean())


class FixedGoalExpert:
    """Push primitives chosen by simulating candidates in a copy of the env."""

    def __init__(
        self,
        env: PushTEnv,
        rng: np.random.Generator,
        goal=FIXED_GOAL,
        candidates: int = 36,
        max_action: float = 0.3,
        noise: float = 0.03,
    ):
        self.env, self.rng, self.goal = env, rng, np.asarray(goal, np.float64)
        self.candidates, self.max_action, self.noise = candidates, max_action, noise
        self.sim = PushTEnv(image_size=16, render_pixels=False)  # the planning model
        self.route: list[np.ndarray] = []  # waypoints to the current push's start
        self.pushes: list[np.ndarray] = []  # the simulated push, replayed action by action
        self.age = 0  # steps spent on the current waypoint
        self.settle = False
        self.sim_steps = 0  # cost of planning, in simulated env steps

    # -- planning -------------------------------------------------------------
    def _push_actions(self, direction: np.ndarray, length: float, err: float) -> list:
        """Constant pushes, slower near the goal (less overshoot where precision counts)."""
        mag = self.max_action * float(np.clip(err / 30.0, 0.35, 1.0))
        n = max(1, int(np.ceil(length / (mag * ACTION_SCALE * 0.6))))
        return [direction * mag] * n

    def _simulate(self, state: np.ndarray, start: np.ndarray, actions) -> np.ndarray:
        s = state.copy()
        if not np.array_equal(start, state[:2]):  # the agent arrives there and stops
            s[:2], s[5:7] = start, 0.0
        self.sim._build(s)  # a fresh space: no contact memory of the last simulation
        self.sim.set_state(s)
        for a in actions:
            self.sim.step(a)
        self.sim_steps += len(actions)
        return self.sim.get_state()

    def plan(self) -> None:
        """Choose the best of `candidates` simulated pushes; route the agent to it."""
        state = self.env.get_state()
        pose = state[2:5]
        err_now = keypoint_error(pose, self.goal)
        outline = tee_outline(*pose)
        edges = np.roll(outline, -1, axis=0) - outline
        lengths = np.linalg.norm(edges, axis=1)
        # the best push is the one that removes the most error per env step it costs,
        # travel to its start included
        step_px = self.max_action * ACTION_SCALE * 0.6

        def rate(err, start, actions):
            travel = np.linalg.norm(start - state[:2]) / step_px
            return (err_now - err) / (travel + len(actions) + 2.0)

        best = (0.0, None)
        # pushes from where the agent is (no travel: how a person keeps pushing)
        here = state[:2]
        to_block = np.asarray(self.env.block.position) - here
        if np.linalg.norm(to_block) < 110.0:
            base = np.arctan2(to_block[1], to_block[0])
            for _ in range(self.candidates // 3):
                ang = base + self.rng.uniform(-0.8, 0.8)
                direction = np.array([np.cos(ang), np.sin(ang)])
                length = self.rng.uniform(4.0, float(np.clip(1.5 * err_now, 8.0, 100.0)))
                actions = self._push_actions(direction, length, err_now)
                after = self._simulate(state, here, actions)
                r = rate(keypoint_error(after[2:5], self.goal), here, actions)
                if r > best[0]:
                    best = (r, (here, actions))
        for _ in range(self.candidates):
            i = self.rng.choice(len(edges), p=lengths / lengths.sum())
            contact = outline[i] + self.rng.uniform(0.15, 0.85) * edges[i]
            inward = np.array([-edges[i][1], edges[i][0]]) / lengths[i]  # outline is CCW
            turn = self.rng.uniform(-0.4, 0.4)
            c, s = np.cos(turn), np.sin(turn)
            direction = np.array([c * inward[0] - s * inward[1], s * inward[0] + c * inward[1]])
            length = self.rng.uniform(2.0, float(np.clip(1.5 * err_now, 4.0, 100.0)))
            start = contact - direction * (AGENT_RADIUS + 4.0)
            actions = self._push_actions(direction, length + 4.0, err_now)
            after = self._simulate(state, start, actions)
            r = rate(keypoint_error(after[2:5], self.goal), start, actions)
            if r > best[0]:
                best = (r, (start, actions))
        if best[1] is None:  # nothing improves: a random small push to get unstuck
            i = self.rng.integers(len(edges))
            contact = outline[i] + 0.5 * edges[i]
            direction = np.array([-edges[i][1], edges[i][0]]) / lengths[i]
            start = contact - direction * (AGENT_RADIUS + 4.0)
            best = (0.0, (start, self._push_actions(direction, 14.0, err_now)))
        start, actions = best[1]
        here = np.array_equal(start, state[:2])
        self.route = [] if here else self._detour(state, start) + [start]
        self.pushes = list(actions)
        self.settle = not here  # the simulated push started at rest

    def _detour(self, state: np.ndarray, start: np.ndarray) -> list[np.ndarray]:
        """Waypoints around the block from the agent to `start` that keep clear of it."""
        from shapely.geometry import LineString, Polygon

        agent = state[:2]
        block = Polygon(tee_outline(*state[2:5])).buffer(AGENT_RADIUS + 3.0)
        if not LineString([agent, start]).intersects(block):
            return []
        centre = np.asarray(block.centroid.coords[0])
        radius = float(np.max(np.linalg.norm(np.asarray(block.exterior.coords) - centre, axis=1)))
        radius += 6.0
        a0 = np.arctan2(*(agent - centre)[::-1])
        a1 = np.arctan2(*(start - centre)[::-1])
        sweep = wrap_angle(a1 - a0)
        n = int(np.ceil(abs(sweep) / (np.pi / 6))) + 1
        ring = [
            centre + radius * np.array([np.cos(a), np.sin(a)])
            for a in a0 + np.linspace(0, sweep, n)
        ]
        return [np.clip(p, AGENT_RADIUS + 8, 512 - AGENT_RADIUS - 8) for p in ring]

    # -- acting ---------------------------------------------------------------
    def __call__(self) -> np.ndarray:
        env = self.env
        pos, vel = np.asarray(env.agent.position), np.asarray(env.agent.velocity)
        while self.route and np.linalg.norm(self.route[0] - pos) < 4.0:
            self.route.pop(0)
            self.age = 0
        self.age += 1
        if self.route and self.age > 12:  # blocked on the way (the block is in it): replan
            self.route, self.pushes = [], []
        if not self.route and not self.pushes:
            self.plan()
            self.age = 0
        if self.route:  # travel, with a little noise
            delta = (self.route[0] - pos) / ACTION_SCALE
            a = np.clip(delta, -self.max_action, self.max_action)
            a = a + self.rng.normal(0.0, self.noise, 2)
        elif self.settle and np.linalg.norm(vel) > 20.0:
            a = np.zeros(2)  # come to rest at the start: the push is then the simulated one
        else:
            self.settle = False
            a = self.pushes.pop(0) + self.rng.normal(0.0, self.noise / 3, 2)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

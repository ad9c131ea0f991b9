"""A scripted Push-T expert that pushes the T to the drawn goal pose (256, 256, pi/4).

DINO-WM's Push-T data are human demonstrations heading for the goal drawn on the
canvas: that is what lets a goal-blind policy read where to go off the picture.
No such demonstrator can be downloaded here, so this one plans with the env's own
physics as its model (a fresh space set to the current state; the block's own
velocity, not in the state, is ~0 between steps as damping 0 stops it): every few
steps it simulates a set of candidate pushes (a contact point on an outer face
of the T, a direction near the inward normal, a length) from the current state
and keeps the one that removes the most error per env step, the walk to it
counted three times over (so pushes near the agent win). It then walks around
the block to the contact point (at 0.7, over twice the pushing pace), hugging the T's
outline 3 px off (so the walk brushes it, as a hand sliding round it does; a T
moved more than 8 px or 8 degrees on the way is planned for again), and pushes.
After a push it keeps contact while it can: short pushes from where it touches
the T are simulated and the best is taken while it removes >= 0.2 px of error
an env step. Pushes keep the human demos' pace (at most 0.3, in units of
100 px; their action std is ~0.2 per axis), and a little action noise is added.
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
        travel_weight: float = 3.0,
        near: float = 110.0,
        here_candidates: int = 12,
        cone: float = 1.2,
        keep_contact: bool = True,
        follow_steps: int = 5,
        follow_gain: float = 0.2,
        travel_action: float = 0.7,
        hug: float | None = 3.0,
        replan_moved: float | None = 8.0,
    ):
        self.env, self.rng, self.goal = env, rng, np.asarray(goal, np.float64)
        self.candidates, self.max_action, self.noise = candidates, max_action, noise
        # an env step walking to a push costs `travel_weight` pushing steps: above 1 the
        # expert prefers to keep pushing from where it is in contact
        self.travel_weight, self.near = travel_weight, near
        self.here_candidates, self.cone = here_candidates, cone
        # keeping contact: after a push, short pushes from where the agent touches the T
        # are simulated and the best continues while it removes `follow_gain` px of error
        # an env step (human demonstrators stay on the block; walking round it is rarer)
        self.travel_action = travel_action  # the walk between pushes (in units of 100 px)
        self.hug = hug  # None: walk round on a circle; else this far off the T's outline
        self.replan_moved = replan_moved  # px or deg the T may move on the walk, else replan
        self.planned_pose = None
        self.keep_contact, self.follow_steps, self.follow_gain = (
            keep_contact,
            follow_steps,
            follow_gain,
        )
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
        def rate(err, start, actions):
            walk_px = self.travel_action * ACTION_SCALE * 0.6
            travel = self.travel_weight * self._path_px(state, start) / walk_px
            return (err_now - err) / (travel + len(actions) + 2.0)

        best = (0.0, None)
        # pushes from where the agent is (no travel: how a person keeps pushing)
        here = state[:2]
        to_block = np.asarray(self.env.block.position) - here
        if np.linalg.norm(to_block) < self.near:
            base = np.arctan2(to_block[1], to_block[0])
            for _ in range(self.here_candidates):
                ang = base + self.rng.uniform(-self.cone, self.cone)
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
        self.planned_pose = state[2:5].copy()  # the block the push was simulated on

    def follow(self) -> list[np.ndarray] | None:
        """The best short push from the agent's current contact with the T, or None when
        the agent is off the T or no short push removes enough error."""
        from shapely.geometry import Point, Polygon

        state = self.env.get_state()
        here = state[:2]
        tee = Polygon(tee_outline(*state[2:5]))
        if tee.distance(Point(here)) > AGENT_RADIUS + 6.0:
            return None
        err_now = keypoint_error(state[2:5], self.goal)
        centre = np.asarray(tee.centroid.coords[0])
        base = np.arctan2(*(centre - here)[::-1])
        best, best_gain = None, self.follow_gain * self.follow_steps
        mag = self.max_action * float(np.clip(err_now / 30.0, 0.35, 1.0))
        for ang in base + np.linspace(-self.cone, self.cone, 9):
            direction = np.array([np.cos(ang), np.sin(ang)])
            actions = [direction * mag] * self.follow_steps
            after = self._simulate(state, here, actions)
            gain = err_now - keypoint_error(after[2:5], self.goal)
            if gain > best_gain:
                best, best_gain = actions, gain
        return best

    def _path_px(self, state: np.ndarray, start: np.ndarray) -> float:
        """The length of the walk to `start`: straight, or round the T by `_detour`."""
        if np.array_equal(start, state[:2]):
            return 0.0
        points = [state[:2], *self._detour(state, start), start]
        return float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:])))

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
        ring = []
        if self.hug is not None:  # the T grown by the agent + hug: where each ray leaves it
            grown = Polygon(tee_outline(*state[2:5])).buffer(AGENT_RADIUS + self.hug).exterior
        for a in a0 + np.linspace(0, sweep, n):
            far = centre + radius * np.array([np.cos(a), np.sin(a)])
            if self.hug is not None:
                cut = LineString([centre, far]).intersection(grown)
                pts = (
                    np.asarray(getattr(cut, "geoms", [cut])[-1].coords)
                    if not cut.is_empty
                    else None
                )
                if pts is not None and len(pts):
                    far = pts[np.argmax(np.linalg.norm(pts - centre, axis=1))]
            ring.append(far)
        return [np.clip(p, AGENT_RADIUS + 8, 512 - AGENT_RADIUS - 8) for p in ring]

    # -- acting ---------------------------------------------------------------
    def __call__(self) -> np.ndarray:
        env = self.env
        pos, vel = np.asarray(env.agent.position), np.asarray(env.agent.velocity)
        # pass through the detour's waypoints (within 20 px), stop precisely at the last
        while self.route and np.linalg.norm(self.route[0] - pos) < (
            4.0 if len(self.route) == 1 else 20.0
        ):
            self.route.pop(0)
            self.age = 0
        self.age += 1
        if self.route and self.age > 12:  # blocked on the way (the block is in it): replan
            self.route, self.pushes = [], []
        if self.route and self.replan_moved is not None:
            # brushing past the T moved it: the simulated push no longer fits, choose again
            pose = env.get_state()[2:5]
            shift = np.linalg.norm(pose[:2] - self.planned_pose[:2])
            turn = abs(wrap_angle(pose[2] - self.planned_pose[2]))
            if shift > self.replan_moved or np.degrees(turn) > self.replan_moved:
                self.route, self.pushes = [], []
        if not self.route and not self.pushes:
            followed = self.follow() if self.keep_contact else None
            if followed:
                self.pushes = followed
            else:
                self.plan()
            self.age = 0
        if self.route:  # travel, with a little noise; full pace past intermediate waypoints
            delta = (self.route[0] - pos) / ACTION_SCALE
            if len(self.route) > 1:
                delta = delta / max(np.linalg.norm(delta), 1e-9) * self.travel_action
            a = np.clip(delta, -self.travel_action, self.travel_action)
            a = a + self.rng.normal(0.0, self.noise, 2)
        elif self.settle and np.linalg.norm(vel) > 20.0:
            a = np.zeros(2)  # come to rest at the start: the push is then the simulated one
        else:
            self.settle = False
            a = self.pushes.pop(0) + self.rng.normal(0.0, self.noise / 3, 2)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

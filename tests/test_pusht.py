import h5py
import hdf5plugin  # noqa: F401  (blosc filter for reading pixels)
import numpy as np
import pytest

from qantara import envs
from qantara.data.collect import collect
from qantara.envs.pusht import FIXED_GOAL, PushTEnv, coverage

from .conftest import replay_hit_rate, same_bytes


@pytest.fixture(scope="module")
def pusht_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("pusht") / "pusht.h5"
    return _mixed(path, workers=1)


def _mixed(path, workers):
    """8 episodes of the weak and edge collectors, half each."""
    kw = {"policy": "mixed"}
    collect(
        "pusht",
        8,
        path,
        seed=4,
        workers=workers,
        max_steps=100,
        progress=False,
        collector_kwargs=kw,
    )
    return path


def test_same_seed_same_bytes(pusht_file, tmp_path):
    again = tmp_path / "again.h5"
    _mixed(again, workers=2)
    assert same_bytes(pusht_file, again)
    with h5py.File(pusht_file) as f:
        assert set(f["collector"][()]) == {0, 1}  # both collectors are in the mix


def test_success_on_hand_placed_states_with_angle_wrap():
    env = PushTEnv()
    env.reset(seed=0)
    goal = np.array([200.0, 200.0, 300.0, 300.0, 0.1, 0, 0])
    env.set_goal_state(goal)
    env.set_state(goal)
    assert env.is_success()
    env.set_state(goal + [10, 0, 10, 0, 0, 0, 0])  # |(10, 0, 10, 0)| = 14.1 < 20
    assert env.is_success()
    env.set_state(goal + [15, 0, 15, 0, 0, 0, 0])  # 21.2 > 20
    assert not env.is_success()
    env.set_state(goal + [0, 0, 0, 0, np.pi / 9 + 0.02, 0, 0])
    assert not env.is_success()
    wrapped = goal.copy()
    wrapped[4] = 0.1 + 2 * np.pi - 0.05  # the same angle, a turn later
    env.set_state(wrapped)
    assert env.is_success()
    env.set_goal_state([200, 200, 300, 300, np.pi - 0.05])
    env.set_state([200, 200, 300, 300, -np.pi + 0.05, 0, 0])  # across the +-pi seam
    assert env.is_success()


def test_fixed_task_uses_coverage():
    env = envs.make("pusht-fixed")
    env.reset(seed=0)
    assert coverage(FIXED_GOAL) == pytest.approx(1.0)
    env.set_state([50, 50, *FIXED_GOAL, 0, 0])
    assert env.is_success()
    env.set_state([50, 50, FIXED_GOAL[0] + 10, FIXED_GOAL[1], FIXED_GOAL[2], 0, 0])
    assert 0.5 < coverage((FIXED_GOAL[0] + 10, FIXED_GOAL[1], FIXED_GOAL[2])) < 0.95
    assert not env.is_success()


def test_the_agent_may_leave_the_board_as_the_benchmarks_does():
    env = PushTEnv()
    env.reset(seed=0, options={"state": [100.0, 256.0, 300.0, 300.0, 0.0, 0.0, 0.0]})
    for _ in range(20):
        env.step([-1.0, 0.0])  # straight into the left wall: a kinematic agent passes it
    assert env.get_state()[0] < 0


def test_velocity_carries_across_steps_and_setting_a_state_runs_a_physics_step():
    env = PushTEnv()
    env.reset(seed=0, options={"state": [100.0, 100.0, 300.0, 300.0, 0.0, 0.0, 0.0]})
    env.step([0.5, 0.0])
    vx = env.get_state()[5]
    assert vx != 0.0  # the agent keeps its velocity into the next step
    env.set_state([100.0, 100.0, 300.0, 300.0, 0.0, 50.0, 0.0])
    assert env.get_state()[0] == pytest.approx(100.0 + 50.0 * 0.01)  # one step of 0.01 s


def test_replaying_recorded_actions_reaches_the_recorded_state(pusht_file):
    with h5py.File(pusht_file) as f:
        state, px = f["state"][9], f["pixels"][9]
    env = PushTEnv()
    env.reset(seed=0)
    env.set_state(state[:5])  # at rest: setting a state runs one physics step
    frame = env.render().astype(int)
    moved = np.abs(frame - px).mean()
    env.set_state(state[:5] - [0, 0, 40, 0, 0])  # the block 40 px away looks different
    assert moved < 0.5 < np.abs(env.render().astype(int) - px).mean()
    # setting a recorded state mid-episode runs a physics step and loses the block's
    # velocity (the benchmark's rule, which its evaluation starts from too): replayed
    # actions reach the state 25 steps later in most windows here, not all
    assert replay_hit_rate(env, pusht_file) >= 0.75


def test_bad_state_is_rejected():
    with pytest.raises(ValueError, match="5 or 7 finite numbers"):
        PushTEnv().set_state([1.0, 2.0, np.nan, 0, 0, 0, 0])


def test_physics_is_the_benchmarks_frictionless_bar_twice_thin_walls():
    import pymunk

    env = PushTEnv()
    assert all(sh.friction == 0.0 for sh in env.space.shapes)
    assert env.block.mass == 1.0 and env.block.moment == pytest.approx(3000.0)
    walls = [sh for sh in env.space.shapes if isinstance(sh, pymunk.Segment)]
    assert len(walls) == 4 and all(w.radius == 2.0 for w in walls)


def test_a_frictionless_push_slides_past_the_face():
    """Pushed at 45 degrees onto the bar's long face, a frictionless contact only transmits
    the normal component: the block moves along the normal, not along the push."""
    env = PushTEnv(render_pixels=False)
    env.set_state([200.0, 200.0, 256.0, 256.0, 0.0, 0.0, 0.0])  # the bar's top face at y 256
    for _ in range(8):
        env.step([0.3, 0.3])
    s = env.get_state()
    assert s[3] > 256.0 + 5  # pushed down, along the face's normal
    assert abs(s[2] - 256.0) < 0.3 * (s[3] - 256.0)  # far less along the face


def test_outline_is_the_union_and_pushes_hit_outer_faces_only():
    from shapely.geometry import Point, Polygon

    from qantara.envs.pusht import tee_outline
    from qantara.envs.pusht_collect import EdgePusher

    outline = tee_outline(300.0, 250.0, 0.7)
    assert len(outline) == 8
    poly = Polygon(outline)
    assert poly.area == pytest.approx(120 * 30 + 30 * 90)
    env = PushTEnv(render_pixels=False)
    env.set_state([60.0, 60.0, 300.0, 250.0, 0.7, 0.0, 0.0])
    pusher = EdgePusher(env, np.random.default_rng(0))
    shoulders = 0
    for _ in range(200):
        pusher.new_push()
        c = pusher.contact
        assert poly.exterior.distance(Point(c)) < 1e-6  # on the outline, never inside
        assert poly.contains(Point(c + 2 * pusher.direction))  # pushing inward
        assert not poly.contains(Point(pusher.approach))  # approached from outside
        body = np.array([[np.cos(0.7), np.sin(0.7)], [-np.sin(0.7), np.cos(0.7)]]) @ (
            c - [300.0, 250.0]
        )
        shoulders += abs(body[1] - 30.0) < 1e-6 and abs(body[0]) > 15.0
    assert shoulders > 0  # the bar's underside beside the stem is pushed too


def test_the_expert_pushes_the_t_onto_the_drawn_goal(tmp_path):
    path = tmp_path / "expert.h5"
    collect("pusht", 4, path, seed=0, workers=1, progress=False)
    with h5py.File(path) as f:
        cov, ep_len, off = f["coverage"][()], f["ep_len"][()], f["ep_offset"][()]
        action, collector = f["action"][()], f["collector"][()]
    final = cov[off + ep_len - 1]
    assert (final > 0.95).sum() >= 3, final  # measured over 50 episodes in the README
    assert (collector == 2).all()
    steps = action[~np.isnan(action).any(1)]
    # 0.35 per axis over 50 episodes (results/data/collect-pusht.json), above the human demos'
    # ~0.2: the walk round the T runs at 0.7, which its success needs (docs/collectors.md)
    assert 0.1 < steps.std(0).mean() < 0.45


def test_goal_subsets_mark_the_goals_that_need_the_block_moved():
    from qantara import envs as registry

    start = np.array([[100.0, 100, 256, 256, 0.0, 0, 0]] * 3)
    goal = start.copy()
    goal[0, :2] += 150  # the agent only: no push needed
    goal[1, 2] += 25  # the block 25 px on
    goal[2, 4] += np.radians(25)  # the block turned 25 degrees
    masks = registry.goal_subsets("pusht", start, goal)
    assert masks["block_must_move"].tolist() == [False, True, True]
    assert registry.goal_subsets("tworoom", start[:, :2], goal[:, :2]) == {}


def test_an_eval_table_reports_the_subset_and_the_host():
    from qantara.eval.evaluate import markdown_table

    row = {
        "success_rate": 50.0,
        "success_rate_unsolved_start": 40.0,
        "success_rate_std": 1.0,
        "episodes": 10,
        "started_solved": 2,
        "latency_ms_per_step": 1.0,
        "throughput_ms_per_step": 1.0,
        "success_rate_block_must_move": 30.0,
        "episodes_block_must_move": 6,
        "predictor_precision": "float32",
    }
    md = markdown_table({"paradigms": {"cem": row}, "provenance": {"cpu": "Some CPU"}})
    assert "cem: SR on episodes where block must move (6 episodes): 30.0" in md
    assert "Host: Some CPU; predictor precision: cem float32" in md

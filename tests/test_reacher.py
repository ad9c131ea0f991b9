import h5py
import hdf5plugin  # noqa: F401  (blosc filter for reading pixels)
import numpy as np
import pytest

from qantara.data.collect import collect
from qantara.envs.checks import wrap_angle as wrap
from qantara.envs.reacher import ReacherEnv, ReacherExpert, inverse_kinematics

from .conftest import replay_hit_rate, same_bytes


@pytest.fixture(scope="module")
def reacher_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("reacher") / "reacher.h5"
    collect("reacher", 6, path, seed=2, workers=1, max_steps=80, progress=False)
    return path


def test_same_seed_same_bytes(reacher_file, tmp_path):
    again = tmp_path / "again.h5"
    collect("reacher", 6, again, seed=2, workers=2, max_steps=80, progress=False)
    assert same_bytes(reacher_file, again)


def test_success_on_hand_placed_states_without_a_shoulder_wrap():
    env = ReacherEnv(render_pixels=False)
    env.reset(seed=0)
    env.set_goal_state([0.5, -1.0, 0, 0, 0.1, 0.1])
    env.set_state([0.5 + 0.04, -1.0 - 0.04, 0, 0, 0.1, 0.1])
    assert env.is_success()
    env.set_state([0.5 + 0.06, -1.0, 0, 0, 0.1, 0.1])
    assert not env.is_success()
    # a full turn is the same picture, but the benchmark compares raw angles: not the goal
    env.set_state([0.5 + 2 * np.pi + 0.01, -1.0, 0, 0, 0.1, 0.1])
    assert not env.is_success()
    env.set_state([0.5, -1.0 + 0.06, 0, 0, 0.1, 0.1])
    assert not env.is_success()
    assert wrap(np.pi + 0.1) == pytest.approx(-np.pi + 0.1)


def test_inverse_kinematics_reaches_the_point():
    rng = np.random.default_rng(0)
    env = ReacherEnv(render_pixels=False)
    env.reset(seed=0)
    for _ in range(20):
        r, th = rng.uniform(0.05, 0.22), rng.uniform(-np.pi, np.pi)
        point = np.array([r * np.cos(th), r * np.sin(th)])
        q = inverse_kinematics(point, np.zeros(2))
        assert abs(q[1]) <= 2.79
        env.set_state([q[0], q[1], 0, 0, 0, 0])
        np.testing.assert_allclose(env.fingertip(), point, atol=1e-6)


def test_expert_reaches_fresh_targets():
    env = ReacherEnv(render_pixels=False)
    rng = np.random.default_rng(1)
    reached = 0
    for ep in range(30):
        env.reset(seed=ep)
        expert = ReacherExpert(env, rng, noise=0.0)
        expert.aim_at_point(env.target())
        for _ in range(200):
            env.step(expert())
            if np.linalg.norm(env.fingertip() - env.target()) < 0.025:  # target + finger radius
                reached += 1
                break
    assert reached / 30 >= 0.9


def test_replaying_recorded_actions_reaches_the_recorded_qpos(reacher_file):
    with h5py.File(reacher_file) as f:
        state, px = f["state"][7], f["pixels"][7]
    env = ReacherEnv()
    env.reset(seed=0)
    env.set_state(state)
    # the recorded state (float32) reproduces the frame up to a pixel's rounding
    assert np.abs(env.render().astype(int) - px).mean() < 0.05
    env.render_pixels = False
    assert replay_hit_rate(env, reacher_file) >= 0.95


def test_bad_state_is_rejected():
    env = ReacherEnv(render_pixels=False)
    with pytest.raises(ValueError, match="6 finite numbers"):
        env.set_state([0.0, 1.0])


def test_the_target_is_invisible_unless_asked_for():
    frames = {}
    for draw in (False, True):
        env = ReacherEnv(draw_target=draw)
        env.reset(seed=0)
        a = [0.3, -0.5, 0, 0, 0.1, 0.1]
        env.set_state(a)
        first = env.render()
        env.set_state(a[:4] + [-0.12, 0.05])  # the same arm, the target elsewhere
        frames[draw] = np.array_equal(first, env.render())
    assert frames[False] and not frames[True]


def test_a_step_ends_at_the_first_repeat_that_reaches_the_goal():
    env = ReacherEnv(render_pixels=False)
    env.reset(seed=0)
    start = [0.0, 0.0, 6.0, 0.0, 0.1, 0.1]  # the shoulder turning fast: 0.12 rad a repeat
    env.set_state(start)
    env.physics.set_control([0.0, 0.0])
    env.physics.step()
    passed = env.physics.data.qpos.copy()  # the pose after the first of the two repeats
    env.set_state(start)
    env.set_goal_state(passed)
    _, reward, terminated, _, info = env.step([0.0, 0.0])
    assert terminated and info["success"] and reward == 1.0
    np.testing.assert_array_equal(env.physics.data.qpos, passed)  # the second repeat skipped


def test_random_collector_and_qpos_columns(tmp_path):
    path = tmp_path / "random.h5"
    collect(
        "reacher",
        2,
        path,
        seed=0,
        workers=1,
        max_steps=30,
        progress=False,
        collector_kwargs={"policy": "random"},
    )
    with h5py.File(path) as f:
        act, qpos, qvel, state = f["action"][()], f["qpos"][()], f["qvel"][()], f["state"][()]
        assert f.attrs["policy"] == "random"
    act = act[~np.isnan(act).any(1)]
    assert act.min() < -0.8 and act.max() > 0.8 and abs(act.mean()) < 0.3
    np.testing.assert_allclose(qpos, state[:, :2], atol=1e-6)
    np.testing.assert_allclose(qvel, state[:, 2:4], atol=1e-6)
    with pytest.raises(ValueError, match="unknown collector policy 'dance'"):
        collect("reacher", 1, tmp_path / "x.h5", collector_kwargs={"policy": "dance"})


def test_mixed_collector_is_expert_or_random_per_episode():
    """`mixed` spends its episode's first draw on the choice, then is exactly that policy."""
    from qantara.envs.reacher import collect_episode

    env = ReacherEnv(render_pixels=False)
    kinds = set()
    for s in range(6):
        mixed = collect_episode(env, np.random.default_rng(s), 12, "mixed")
        rng = np.random.default_rng(s)
        kind = "random" if rng.random() < 0.5 else "expert"
        kinds.add(kind)
        same = collect_episode(env, rng, 12, kind)
        np.testing.assert_array_equal(mixed["action"], same["action"])
        np.testing.assert_array_equal(mixed["qpos"], same["qpos"])
    assert kinds == {"expert", "random"}

import h5py
import hdf5plugin  # noqa: F401  (blosc filter for reading pixels)
import numpy as np
import pytest

from qantara import envs
from qantara.data.collect import collect
from qantara.envs.pusht import AGENT_RADIUS, BOARD, FIXED_GOAL, PushTEnv, coverage, tee_world

from .conftest import replay_hit_rate, same_bytes


@pytest.fixture(scope="module")
def pusht_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("pusht") / "pusht.h5"
    collect("pusht", 8, path, seed=4, workers=1, max_steps=100, progress=False)
    return path


def test_same_seed_same_bytes(pusht_file, tmp_path):
    again = tmp_path / "again.h5"
    collect("pusht", 8, again, seed=4, workers=2, max_steps=100, progress=False)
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


def test_agent_and_block_never_leave_the_board():
    env = PushTEnv()
    rng = np.random.default_rng(0)
    for ep in range(3):
        env.reset(seed=ep)
        for _ in range(150):
            env.step(rng.uniform(-1, 1, 2))
            s = env.get_state()
            assert AGENT_RADIUS - 1e-6 <= s[0] <= BOARD - AGENT_RADIUS + 1e-6
            assert AGENT_RADIUS - 1e-6 <= s[1] <= BOARD - AGENT_RADIUS + 1e-6
            pts = np.concatenate(tee_world(*s[2:5]))
            assert pts.min() > 0 and pts.max() < BOARD


def test_replaying_recorded_actions_reaches_the_recorded_state(pusht_file):
    with h5py.File(pusht_file) as f:
        state, px = f["state"][9], f["pixels"][9]
    env = PushTEnv()
    env.reset(seed=0)
    env.set_state(state)
    assert np.array_equal(env.render(), px)  # the recorded state reproduces the frame
    assert replay_hit_rate(env, pusht_file) >= 0.95


def test_bad_state_is_rejected():
    with pytest.raises(ValueError, match="7 finite numbers"):
        PushTEnv().set_state([1.0, 2.0, np.nan, 0, 0, 0, 0])

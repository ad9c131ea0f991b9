import h5py
import numpy as np
import pytest

from qantara import envs
from qantara.data.collect import collect
from qantara.envs.tworoom import WORLD, TwoRoomEnv, move

from .conftest import replay_hit_rate, same_bytes


def test_registry_makes_tworoom_and_rejects_unknown():
    env = envs.make("tworoom", image_size=224)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"].shape == (224, 224, 3) and obs["pixels"].dtype == np.uint8
    with pytest.raises(KeyError, match="unknown environment"):
        envs.make("nope")


def test_same_seed_same_bytes_regardless_of_workers(tmp_path):
    a, b, c = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    collect("tworoom", 6, a, seed=5, workers=1, max_steps=30, progress=False)
    collect("tworoom", 6, b, seed=5, workers=2, max_steps=30, progress=False)
    collect("tworoom", 6, c, seed=6, workers=1, max_steps=30, progress=False)
    assert same_bytes(a, b)
    assert not same_bytes(a, c, columns=("pixels",))


def test_success_on_hand_placed_states():
    env = TwoRoomEnv()
    env.reset(seed=0)
    r = env.layout.success_radius  # 16 px of 224 -> 4.57 of 64
    assert r == pytest.approx(16 * 64 / 224)
    env.set_goal_state([20.0, 20.0])
    env.set_state([20.0 + 0.9 * r, 20.0])
    assert env.is_success()
    env.set_state([20.0 + 1.1 * r, 20.0])
    assert not env.is_success()
    env.set_state([20.0 + 0.6 * r, 20.0 + 0.6 * r])  # diagonal: 0.85 r
    assert env.is_success()


def test_wall_blocks_outside_the_door_and_door_lets_through():
    env = TwoRoomEnv()
    L = env.layout
    pos = np.array([L.wall_lo - 0.5, 12.0])  # left of the wall, far from the door
    new = move(L, pos, np.array([1.0, 0.0]))
    assert new[0] < L.wall_lo
    pos = np.array([L.wall_lo - 0.5, L.door_y])
    for _ in range(4):
        pos = move(L, pos, np.array([1.0, 0.0]))
    assert pos[0] > L.wall_hi


def test_agent_stays_on_the_board():
    env = TwoRoomEnv()
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(500):
        env.step(rng.uniform(-1, 1, 2))
        assert env.layout.lo <= env.pos[0] <= env.layout.hi
        assert env.layout.lo <= env.pos[1] <= env.layout.hi
        assert 0 < env.pos[0] < WORLD


def test_bad_action_is_rejected():
    env = TwoRoomEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step([np.nan, 0.0])


def test_expert_reaches_its_first_target_in_most_episodes(tworoom_file):
    with h5py.File(tworoom_file) as f:
        reached, ep = f["reached"][()], f["ep_idx"][()]
        n = len(f["ep_len"])
    rate = np.mean([reached[ep == e].any() for e in range(n)])
    assert rate >= 0.8


def test_replaying_recorded_actions_reaches_the_recorded_goal(tworoom_file):
    env = TwoRoomEnv()
    env.reset(seed=0)
    assert replay_hit_rate(env, tworoom_file, windows=100) >= 0.95


def test_rendered_frame_matches_recorded_pixels(tworoom_file):
    with h5py.File(tworoom_file) as f:
        px, state = f["pixels"][50], f["state"][50]
    env = TwoRoomEnv()
    env.reset(seed=0)
    env.set_state(state)
    assert np.array_equal(env.render(), px)

import h5py
import numpy as np
import pytest

from qantara import envs
from qantara.data.collect import collect
from qantara.envs.tworoom import WORLD, TwoRoomEnv, in_wall_band, move
from qantara.errors import ConfigError

from .conftest import replay_hit_rate, same_bytes


def test_registry_makes_tworoom_and_rejects_unknown():
    env = envs.make("tworoom", image_size=224)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"].shape == (224, 224, 3) and obs["pixels"].dtype == np.uint8
    with pytest.raises(ConfigError, match="unknown environment"):
        envs.make("nope")


def test_same_seed_same_bytes_regardless_of_workers(tmp_path):
    a, b, c = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    collect("tworoom", 6, a, seed=5, workers=1, max_steps=30, progress=False)
    collect("tworoom", 6, b, seed=5, workers=2, max_steps=30, progress=False)
    collect("tworoom", 6, c, seed=6, workers=1, max_steps=30, progress=False)
    assert same_bytes(a, b)
    assert not same_bytes(a, c, columns=("pixels",))


def test_geometry_and_speed_are_tworoom_v1s():
    L = TwoRoomEnv().layout
    assert (WORLD, L.border, L.wall_x, L.wall_thickness) == (224.0, 14.0, 112.0, 10.0)
    assert (L.door_y, L.door_half, L.agent_radius, L.dot_std) == (49.0, 14.0, 7.0, 7.0)
    assert (L.speed, L.success_radius) == (5.0, 16.0)
    new = move(L, np.array([60.0, 150.0]), np.array([1.0, -0.5]))  # free space
    np.testing.assert_allclose(new, [65.0, 147.5])
    np.testing.assert_allclose(move(L, np.array([60.0, 150.0]), [3.0, 0.0]), [65.0, 150.0])


def test_success_on_hand_placed_states():
    env = TwoRoomEnv()
    env.reset(seed=0)
    env.set_goal_state([60.0, 60.0])
    env.set_state([60.0 + 15.9, 60.0])
    assert env.is_success()
    env.set_state([60.0 + 16.1, 60.0])
    assert not env.is_success()
    env.set_state([60.0 + 11.0, 60.0 + 11.0])  # diagonal: 15.6
    assert env.is_success()


def test_walls_stop_the_centre_at_the_benchmarks_offsets_and_the_door_is_widened():
    L = TwoRoomEnv().layout
    pos = np.array([95.0, 150.0])  # left of the wall, far from the door
    for _ in range(5):
        pos = move(L, pos, np.array([1.0, 0.0]))
    assert pos[0] == 99.5  # put back at x = 112 - 5 - 7 - 0.5
    pos = np.array([130.0, 150.0])  # from the right
    for _ in range(5):
        pos = move(L, pos, np.array([-1.0, 0.0]))
    assert pos[0] == 124.5
    # the door tests the centre's y only, widened by 1.75: y = 64 passes (the disc overlaps)
    pos = np.array([95.0, 64.0])
    for _ in range(8):
        pos = move(L, pos, np.array([1.0, 0.0]))
    assert pos[0] > L.wall_hi + L.agent_radius
    pos = np.array([95.0, 65.0])  # just outside [33.25, 64.75]: stopped
    for _ in range(8):
        pos = move(L, pos, np.array([1.0, 0.0]))
    assert pos[0] == 99.5
    # inside the wall's band, a step that leaves the door's y-range is put back by its side
    np.testing.assert_allclose(move(L, np.array([110.0, 60.0]), [0.0, 1.0]), [99.5, 65.0])
    np.testing.assert_allclose(move(L, np.array([113.0, 60.0]), [0.0, 1.0]), [124.5, 65.0])


def test_agent_centre_stays_on_the_board():
    env = TwoRoomEnv()
    env.reset(seed=1)
    L = env.layout
    rng = np.random.default_rng(0)
    for _ in range(500):
        env.step(rng.uniform(-1, 1, 2))
        assert L.lo <= env.pos[0] <= L.hi and L.lo <= env.pos[1] <= L.hi
        assert not in_wall_band(L, env.pos[0]) or L.in_door(env.pos[1])


def test_look_is_tworoom_v1s_and_the_target_is_not_drawn():
    env = TwoRoomEnv(image_size=224)
    env.reset(seed=0)
    env.set_state([60.0, 150.0])
    env.set_goal_state([170.0, 40.0])
    img = env.render()
    assert img[5, 5].tolist() == [255, 255, 255]  # outside the border lines
    assert img[12, 100].tolist() == [0, 0, 0]  # a border line (rows 10-13)
    assert img[150, 112].tolist() == [0, 0, 0]  # the wall
    assert img[49, 112].tolist() == [255, 255, 255]  # the door
    assert img[100, 180].tolist() == [255, 255, 255]  # empty floor
    assert img[150, 60].tolist() == [255, 0, 0]  # the dot's centre is pure red
    env.set_goal_state([100.0, 100.0])
    assert np.array_equal(env.render(), img)
    small = TwoRoomEnv(image_size=64)
    small.set_state([60.0, 150.0])
    assert small.render().shape == (64, 64, 3)


def test_episodes_end_on_arrival_and_lengths_vary(tworoom_file):
    with h5py.File(tworoom_file) as f:
        ep_len, reached, off = f["ep_len"][()], f["reached"][()], f["ep_offset"][()]
        state, pos_agent = f["state"][()], f["pos_agent"][()]
    assert np.array_equal(state, pos_agent)
    assert len(set(ep_len.tolist())) > 5
    for n, o in zip(ep_len, off):
        assert reached[o : o + n - 1].sum() == 0  # nothing after the arrival
        assert reached[o + n - 1] == 1 or n == 101  # arrived, or ran out of steps


def test_few_windows_start_solved(tmp_path):
    from qantara.data.stats import started_solved

    path = tmp_path / "tr.h5"
    collect("tworoom", 150, path, seed=1, workers=1, progress=False)
    frac = started_solved("tworoom", path)["started_solved_fraction"]
    # 12% before TwoRoom-v1 (the collector kept going after arrival, U-turns included);
    # the noisy expert alone leaves ~3% even in free space (see the README)
    assert frac < 0.12, frac


def test_bad_action_is_rejected():
    env = TwoRoomEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step([np.nan, 0.0])


def test_far_targets_give_the_papers_long_episodes(tmp_path):
    path = tmp_path / "tr.h5"
    collect("tworoom", 60, path, seed=2, workers=1, progress=False)
    with h5py.File(path) as f:
        reached, ep_len, st = f["reached"][()], f["ep_len"][()], f["state"][()]
        target, off = f["target"][()], f["ep_offset"][()]
    steps = ep_len - 1
    assert 80 <= steps.mean() <= 100  # the paper's data average 92 steps
    assert reached.sum() / len(ep_len) >= 0.3  # the noisy expert arrives in part of them
    # every target lies in the other room from its episode's start
    assert np.all((st[off, 0] < 112) != (target[off, 0] < 112))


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


@pytest.mark.parametrize("name", ["tworoom", "pusht", "reacher", "cube"])
def test_set_goal_state_rejects_nan_and_wrong_shapes(name):
    kw = {} if name == "tworoom" else {"render_pixels": False}
    env = envs.make(name, **kw)
    env.reset(seed=0)
    good = np.asarray(env.get_state(), np.float64)
    env.set_goal_state(good)
    bad = good.copy()
    bad[-1] = np.nan
    with pytest.raises(ValueError, match="finite numbers"):
        env.set_goal_state(bad)
    with pytest.raises(ValueError, match="finite numbers"):
        env.set_goal_state(good[:1])


def test_collect_cli_selects_the_cube_look_and_checks_options(tmp_path, capsys):
    import json

    from qantara.cli import main as cli

    out = tmp_path / "c.h5"
    args = ["collect", "cube", "--episodes", "1", "--max-steps", "2", "--workers", "1"]
    assert cli(args + ["--out", str(out), "--look", "fast"]) == 0
    with h5py.File(out) as f:
        assert json.loads(f.attrs["env_kwargs"])["look"] == "fast"
    rc = cli(["collect", "tworoom", "--episodes", "1", "--out", str(out), "--look", "fast"])
    assert rc == 2 and "--look is Cube's and Reacher's option" in capsys.readouterr().err
    rc = cli(["collect", "tworoom", "--episodes", "1", "--out", str(out), "--policy", "random"])
    assert rc == 2 and "unknown collector policy" in capsys.readouterr().err

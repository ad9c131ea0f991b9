import h5py
import hdf5plugin  # noqa: F401  (blosc filter for reading pixels)
import numpy as np
import pytest

from qantara.data.clips import ClipDataset
from qantara.data.collect import collect
from qantara.data.stats import started_solved
from qantara.envs.cube import SUCCESS_RADIUS, CubeEnv
from qantara.eval.protocol import load_eval_data

from .conftest import replay_hit_rate, same_bytes


@pytest.fixture(scope="module")
def cube_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cube") / "cube.h5"
    collect(
        "cube",
        2,
        path,
        seed=1,
        workers=1,
        max_steps=60,
        progress=False,
        collector_kwargs={"render_every": 5},
    )
    return path


@pytest.fixture(scope="module")
def env():
    e = CubeEnv(render_pixels=False)
    e.reset(seed=0)
    return e


def test_same_seed_same_bytes(cube_file, tmp_path):
    again = tmp_path / "again.h5"
    collect(
        "cube",
        2,
        again,
        seed=1,
        workers=2,
        max_steps=60,
        progress=False,
        collector_kwargs={"render_every": 5},
    )
    assert same_bytes(cube_file, again)


def test_success_is_cube_position_within_4cm(env):
    state = env.get_state()
    goal = state.copy()
    env.set_state(state)
    env.set_goal_state(goal)
    assert env.is_success()
    moved = goal.copy()
    moved[14] += 0.9 * SUCCESS_RADIUS
    env.set_goal_state(moved)
    assert env.is_success()
    moved[14] += 0.2 * SUCCESS_RADIUS
    env.set_goal_state(moved)
    assert not env.is_success()
    turned = goal.copy()
    turned[17:21] = [0.0, 0.0, 0.0, 1.0]  # another orientation: position only counts
    env.set_goal_state(turned)
    assert env.is_success()


def test_only_rendered_frames_are_used(cube_file):
    with h5py.File(cube_file) as f:
        rendered, step = f["rendered"][()].astype(bool), f["step_idx"][()]
        px = f["pixels"][()]
    assert np.array_equal(rendered, step % 5 == 0)
    assert px[~rendered].max() == 0 and px[rendered].max() > 0
    ds = ClipDataset(cube_file)
    assert (step[ds.starts] % 5 == 0).all()
    data = load_eval_data(cube_file, starts_seed=0, episodes=10)
    assert rendered[data["starts"].rows].all() and rendered[data["starts"].goal_rows].all()


def test_started_solved_windows_are_counted(cube_file, env):
    stats = started_solved("cube", cube_file)
    with h5py.File(cube_file) as f:
        st, step = f["state"][()], f["step_idx"][()]
        ep_len = f["ep_len"][()]
    rows = [r for r in range(len(st)) if step[r] % 5 == 0 and step[r] + 25 < ep_len[0]]
    manual = sum(np.linalg.norm(st[r, 14:17] - st[r + 25, 14:17]) <= SUCCESS_RADIUS for r in rows)
    assert stats["windows"] == len(rows) and stats["started_solved"] == manual


def test_replaying_recorded_actions_reaches_the_recorded_cube_pose(cube_file, env):
    assert replay_hit_rate(env, cube_file, windows=20) >= 0.95


def test_rendered_frame_matches_the_recorded_state(cube_file):
    with h5py.File(cube_file) as f:
        state, px = f["state"][10], f["pixels"][10]
    e = CubeEnv()
    e.reset(seed=0)
    e.set_state(state)
    assert np.abs(e.render().astype(int) - px).max() <= 2


def test_frame_is_ogbench_visual_cube_single_at_the_same_state():
    import gymnasium as gym
    import ogbench  # noqa: F401  (registers the envs)

    ours = CubeEnv(image_size=224, look="original")  # the benchmark renders at 224
    ours.reset(seed=3)
    og = gym.make(
        "visual-cube-single-v0",
        mode="data_collection",
        terminate_at_goal=False,
        width=224,
        height=224,
    ).unwrapped
    og.reset(seed=3)
    ours.step(np.array([0.3, -0.2, 0.1, 0.0, 0.5]))  # a state after a step, not a reset
    state = ours.get_state()
    nq, nv = og._model.nq, og._model.nv
    og._data.qpos[:], og._data.qvel[:] = state[:nq], state[nq : nq + nv]
    og._data.mocap_pos[og._cube_target_mocap_ids[0]] = state[-3:]
    import mujoco

    mujoco.mj_forward(og._model, og._data)
    np.testing.assert_array_equal(ours.render(), og.render())


def test_trajectories_do_not_depend_on_which_frames_are_rendered(tmp_path):
    paths = {}
    for k in (1, 5):
        paths[k] = tmp_path / f"every{k}.h5"
        collect(
            "cube",
            1,
            paths[k],
            seed=7,
            workers=1,
            max_steps=40,
            progress=False,
            collector_kwargs={"render_every": k},
        )
    assert same_bytes(paths[1], paths[5], columns=("state", "action", "qpos", "qvel"))


def test_proprio_follows_set_state_and_the_mesh_cache_names_the_ogbench_version(env):
    from importlib.metadata import version

    from qantara.envs.cube import simplified_descriptions

    other = CubeEnv(render_pixels=False)
    other.reset(seed=11)
    env.set_state(other.get_state())
    pinch = env._og._data.site_xpos[env._og._pinch_site_id]
    np.testing.assert_allclose(env._obs()["proprio"][:3], pinch, atol=1e-9)
    np.testing.assert_allclose(env._obs()["proprio"], other._obs()["proprio"], atol=1e-6)
    assert f"ogbench-{version('ogbench')}-" in str(simplified_descriptions())


def test_qpos_and_qvel_columns(cube_file):
    with h5py.File(cube_file) as f:
        qpos, qvel, state = f["qpos"][()], f["qvel"][()], f["state"][()]
    np.testing.assert_allclose(qpos, state[:, :21], atol=1e-6)
    np.testing.assert_allclose(qvel, state[:, 21 : 21 + qvel.shape[1]], atol=1e-5)


def test_rollout_segments_read_only_rendered_frames(cube_file):
    """The rollout figure's ground truth is drawn frames, never the blank unrendered rows."""
    from qantara.report.rollouts import read_segments

    norm = ClipDataset(cube_file).normaliser
    seg = read_segments(cube_file, norm, frameskip=5, steps=4, episodes=3, seed=1)
    with h5py.File(cube_file) as f:
        rendered = f["rendered"][()].astype(bool)
    for _, s in seg["starts"]:
        assert rendered[s + 5 * np.arange(5)].all()
    assert (seg["frames"].reshape(len(seg["starts"]), 5, -1).max(-1) > 0).all()


def test_the_markov_oracle_is_the_default_collector_and_the_plan_oracle_an_option():
    from qantara import envs as registry
    from qantara.errors import ConfigError

    spec = registry.spec("cube")
    assert spec.policies == ("markov", "plan")
    spec.check_collector({"policy": "plan"})
    with pytest.raises(ConfigError, match="markov, plan"):
        spec.check_collector({"policy": "random"})

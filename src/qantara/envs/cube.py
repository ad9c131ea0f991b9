"""OGBench Cube (visual-cube-single), position-only success, the benchmark's look by default.

The `original` look (default) is the benchmark's picture: ogbench's shipped
scene (4096 shadow map, 4x multisampling, 185k-triangle arm meshes, the arm
translucent as in its visual envs) rendered at 224 px, then resized to the
model's size with PIL's bilinear filter as stable-worldmodel's pipeline does.
Rendering is this environment's cost on a CPU, so a `fast` look stays as an
option for collection speed (results/data/collect-looks.json): shadow map 1024, no
multisampling, arm meshes simplified once from the ones the installed ogbench
ships (duplicate vertices merged first, then quadric decimation to about a
quarter of the faces, cached under $QANTARA_CACHE, default ~/.cache/qantara),
drawn straight at the model's size.

Frames come from the `front_pixels` camera, the visual env's observation (the
env is switched to state observations so that ogbench does not render every
step, which would otherwise make it pick its `front` camera). Stepping is
ogbench's own, whether or not a frame is rendered: a frame is drawn from the
state after forward kinematics, and the simulation data are restored afterwards
(ogbench's control reads positions one substep stale after mj_step; refreshing
them only on rendered steps would make rendered and unrendered runs diverge).

State (what `set_state` takes and datasets record): qpos (21), qvel, then the
target cube position (3). Success: the cube within 0.04 m of the target; a
successful step ends the episode (terminated).
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings
from pathlib import Path

from ..errors import ConfigError

os.environ.setdefault("MUJOCO_GL", "egl" if sys.platform.startswith("linux") else "glfw")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from .checks import (  # noqa: E402
    checked_action,
    checked_render_mode,
    checked_state,
    pipeline_resize,
    step_info,
)

SUCCESS_RADIUS = 0.04
CUBE_QPOS = slice(14, 17)
CAMERA = "front_pixels"  # the camera of ogbench's visual-cube-single observations
CANVAS = 224  # the benchmark renders at this size, then resizes
KEEP_FACES = 0.23  # 185k -> ~42k triangles over the arm


def cache_root() -> Path:
    return Path(os.environ.get("QANTARA_CACHE", Path.home() / ".cache" / "qantara"))


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    verts, faces = [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            faces += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return np.asarray(verts, np.float64), np.asarray(faces, np.int64)


def simplify_obj(src: Path, dst: Path, keep: float = KEEP_FACES) -> tuple[int, int]:
    """Merge duplicate vertices (OBJ exports split them per face/normal), decimate."""
    import fast_simplification

    v, f = _read_obj(src)
    uniq, inverse = np.unique(np.round(v, 7), axis=0, return_inverse=True)
    f = inverse.reshape(-1)[f]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    if len(f) > 500:
        v2, f2 = fast_simplification.simplify(
            uniq.astype(np.float32), f.astype(np.int32), target_reduction=1.0 - keep
        )
    else:
        v2, f2 = uniq, f
    lines = [f"v {a:.7g} {b:.7g} {c:.7g}" for a, b, c in v2]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f2]
    dst.write_text("\n".join(lines) + "\n")
    return len(f), len(f2)


def simplified_descriptions() -> Path:
    """A copy of ogbench's scene descriptions with simplified UR5e meshes (made once)."""
    from importlib.metadata import version as installed_version

    import ogbench

    src = Path(ogbench.__file__).parent / "manipspace" / "descriptions"
    version = installed_version("ogbench")  # the wheel's metadata: a new release, a new cache
    out = cache_root() / f"ogbench-{version}-simplified-{KEEP_FACES}" / "descriptions"
    if out.exists():
        return out
    tmp = out.parent.with_name(out.parent.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp / "descriptions")
    for obj in sorted((tmp / "descriptions" / "universal_robots_ur5e" / "assets").glob("*.obj")):
        simplify_obj(obj, obj)
    out.parent.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.replace(tmp, out.parent)
    except OSError:  # another process made it first
        shutil.rmtree(tmp, ignore_errors=True)
    return out


class CubeEnv(gym.Env):
    """Single-cube pick-and-place from pixels; the target is not drawn."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        image_size: int = 64,
        look: str = "original",
        render_pixels: bool = True,
        render_mode: str | None = None,
    ):
        from ogbench.manipspace.envs.cube_env import CubeEnv as OGCube

        self.render_mode = checked_render_mode(render_mode)

        if look not in ("fast", "original"):
            raise ConfigError(f"look must be 'fast' or 'original', got {look!r}")
        self.image_size, self.look, self.render_pixels = int(image_size), look, render_pixels
        with warnings.catch_warnings():  # ogbench's float64 Box bounds warn on creation
            warnings.simplefilter("ignore", UserWarning)
            self._og = OGCube(
                env_type="single",
                ob_type="pixels",
                width=self.image_size if look == "fast" else CANVAS,
                height=self.image_size if look == "fast" else CANVAS,
                visualize_info=False,
                mode="data_collection",
                terminate_at_goal=False,
            )
        if look == "fast":
            self._og._desc_dir = simplified_descriptions()
            build = self._og.build_mjcf_model

            def fast_build():
                root = build()
                root.visual.quality.shadowsize = 1024
                root.visual.quality.offsamples = 0
                return root

            self._og.build_mjcf_model = fast_build
        self._og.reset(seed=0)
        self._og._ob_type = "states"  # the look is compiled; we render only when asked
        self.action_space = gym.spaces.Box(-1.0, 1.0, self._og.action_space.shape, np.float32)
        s = self.image_size
        self.observation_space = gym.spaces.Dict(
            pixels=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            proprio=gym.spaces.Box(-np.inf, np.inf, (9,), np.float32),
        )
        self._target_id = self._og._cube_target_mocap_ids[0]
        self._scratch = None  # MjData the renderer restores the simulation from

    @property
    def data(self):
        return self._og._data

    def target(self) -> np.ndarray:
        return self.data.mocap_pos[self._target_id].copy()

    def cube(self) -> np.ndarray:
        return self.data.qpos[CUBE_QPOS].copy()

    def get_state(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, self.target()]).astype(np.float64)

    def set_state(self, state) -> None:
        import mujoco

        nq, nv = self._og._model.nq, self._og._model.nv
        state = checked_state(state, (nq + nv + 3,), "Cube", "state (qpos, qvel, target xyz)")
        d = self.data
        d.qpos[:], d.qvel[:] = state[:nq], state[nq : nq + nv]
        d.mocap_pos[self._target_id] = state[-3:]
        mujoco.mj_forward(self._og._model, d)
        self._info = self._og.compute_ob_info()  # proprio of the new state, not the last step's

    def set_goal_state(self, state) -> None:
        """Goal = the cube position of a (later) state (a full state, or qpos at least)."""
        nq, nv = self._og._model.nq, self._og._model.nv
        state = checked_state(state, (nq, nq + nv + 3), "Cube", "goal state (qpos or a state)")
        self.data.mocap_pos[self._target_id] = state[CUBE_QPOS]

    def is_success(self) -> bool:
        return bool(np.linalg.norm(self.cube() - self.target()) <= SUCCESS_RADIUS)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        _, info = self._og.reset(seed=int(self.np_random.integers(2**31)))
        for _ in range(100):  # a target the cube already sits on is sampled again
            if not self.is_success():
                break
            self._og.set_new_target(return_info=False)
        self._info = info
        if options and "state" in options:
            self.set_state(options["state"])
        if options and "goal_state" in options:
            self.set_goal_state(options["goal_state"])
        return self._obs(), step_info(self.is_success(), self.get_state())

    def step(self, action):
        a = checked_action(action, self.action_space.shape[0], "Cube")
        _, _, _, _, info = self._og.step(a)
        self._info = info
        success = self.is_success()
        return self._obs(), float(success), success, False, step_info(success, self.get_state())

    def render(self) -> np.ndarray:
        """The `front_pixels` frame of the current state. After mj_step MuJoCo's positions
        lag one substep behind qpos: forward kinematics makes the frame match the state,
        then the data are restored, so rendering never changes the dynamics."""
        import mujoco

        model, d = self._og._model, self.data
        if self._scratch is None:
            self._scratch = mujoco.MjData(model)
        mujoco.mj_copyData(self._scratch, model, d)
        mujoco.mj_forward(model, d)
        try:
            img = self._og.render(camera=CAMERA)
        finally:
            mujoco.mj_copyData(d, model, self._scratch)
        return img if self.look == "fast" else pipeline_resize(img, self.image_size)

    def _obs(self, render: bool | None = None) -> dict:
        info = self._info
        proprio = np.concatenate(
            [
                info["proprio/effector_pos"],
                info["proprio/effector_yaw"],
                info["proprio/gripper_opening"],
                info["proprio/joint_pos"][:4],
            ]
        )
        draw = self.render_pixels if render is None else render
        px = self.render() if draw else np.zeros((self.image_size,) * 2 + (3,), np.uint8)
        return {"pixels": px, "proprio": proprio.astype(np.float32)}


POLICIES = ("markov", "plan")
MARKOV_NOISE = 0.1  # xi ~ U(0, 0.1) per episode, as stable-worldmodel's Cube collector
NOISE_SCALE = np.array([1.0, 1.0, 1.0, 3.0, 10.0])  # xyz, yaw, gripper


def collect_episode(
    env: CubeEnv,
    rng: np.random.Generator,
    max_steps: int = 200,
    render_every: int = 1,
    policy: str = "markov",
) -> dict:
    """One episode of ogbench's scripted oracle, a new target whenever it is done.

    `markov` (default, stable-worldmodel's Cube collector since February 2026): the
    Markov oracle (min_norm 0.4) plus N(0, (xi x [1, 1, 1, 3, 10])^2) action noise, xi
    drawn per episode from U(0, 0.1). `plan`: the plan oracle (noise 0.1, smoothing
    0.5), whose cube stays put in more windows. With render_every = k > 1 only rows with
    step % k == 0 are rendered (the rows a clip with frameskip k starting on such a row
    reads); `rendered` marks them.
    """
    from ogbench.manipspace.oracles.markov.cube_markov import CubeMarkovOracle
    from ogbench.manipspace.oracles.plan.cube_plan import CubePlanOracle

    if policy not in POLICIES:
        raise ConfigError(f"Cube policy must be one of {POLICIES}, got {policy!r}")
    np.random.seed(int(rng.integers(2**31)))  # the oracles draw from numpy's global RNG
    env.reset(seed=int(rng.integers(2**31)))
    og = env._og
    if policy == "markov":
        oracle, xi = CubeMarkovOracle(env=og, min_norm=0.4), rng.uniform(0, MARKOV_NOISE)
    else:
        oracle, xi = CubePlanOracle(env=og, noise=0.1, noise_smoothing=0.5), 0.0
    ob, info = og.set_new_target()
    env._info = info
    oracle.reset(ob, info)
    names = ("pixels", "action", "proprio", "state", "qpos", "qvel", "rendered")
    rows: dict[str, list] = {k: [] for k in names}

    def record(t):
        draw = t % render_every == 0
        o = env._obs(render=draw)
        rows["pixels"].append(o["pixels"])
        rows["proprio"].append(o["proprio"])
        rows["state"].append(env.get_state())
        rows["qpos"].append(env.data.qpos.astype(np.float32))
        rows["qvel"].append(env.data.qvel.astype(np.float32))
        rows["rendered"].append(np.int8(draw))

    record(0)
    draw, env.render_pixels = env.render_pixels, False  # `record` decides what to render
    try:
        for t in range(max_steps):
            if oracle.done:
                ob, info = og.set_new_target()
                env._info = info
                oracle.reset(ob, info)
            a = np.asarray(oracle.select_action(None, env._info), np.float64)
            if xi > 0:
                a = a + rng.normal(0.0, xi * NOISE_SCALE)
            a = np.clip(a, -1, 1).astype(np.float32)
            rows["action"].append(a)
            env.step(a)
            record(t + 1)
    finally:
        env.render_pixels = draw
    rows["action"].append(np.full(env.action_space.shape, np.nan, np.float32))
    return {k: np.stack(v) for k, v in rows.items()}

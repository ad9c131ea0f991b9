import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "2")


@pytest.fixture(scope="session")
def tworoom_file(tmp_path_factory):
    """A small Two-Room dataset shared by the tests (40 episodes of at most 100 steps)."""
    from qantara.data.collect import collect

    path = tmp_path_factory.mktemp("data") / "tworoom.h5"
    collect("tworoom", 40, path, seed=3, workers=1, max_steps=100, progress=False)
    return path


@pytest.fixture(scope="session")
def tiny_run(tworoom_file, tmp_path_factory):
    """A 6-step run of the tiny config on the Two-Room file: a real checkpoint to read."""
    from qantara.train.loop import train

    cfg = tiny_config()
    cfg.train.steps = 6
    run = tmp_path_factory.mktemp("tiny") / "run"
    train(tworoom_file, cfg, run, progress=False)
    return run


def load_script(relpath: str):
    """A benchmark script (a path under the repository) imported as a module, so a test
    can call its functions (the scripts are not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / relpath
    spec = importlib.util.spec_from_file_location(f"script_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def tiny_config(model: str = "qantara"):
    """The cpu preset (of Qantara or a baseline) shrunk so a training step takes milliseconds."""
    from qantara.config import preset

    cfg = preset("cpu", model)
    cfg.encoder.cnn_channels = (8, 8, 16, 16)
    cfg.encoder.projector_hidden = 32
    cfg.encoder.latent_dim = cfg.predictor.latent_dim = 16
    cfg.predictor.width, cfg.predictor.depth = 32, 2
    cfg.predictor.heads, cfg.predictor.head_dim = 2, 16
    cfg.predictor.mlp_dim = cfg.predictor.head_hidden = 64
    cfg.objective.sigreg_projections = 32
    cfg.train.batch_size, cfg.train.log_every, cfg.train.ckpt_every = 8, 1, 5
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 16, 4, 2
    cfg.plan.precision = "fp32"  # exactness tests; 'auto' would pick bf16 on AMX CPUs
    return cfg.with_action_dim(2).validate()


def randomise_zero_init(model, std=0.05, seed=0):
    """Zero-initialised layers hide bugs (everything is the identity): perturb them."""
    import torch

    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            if p.abs().sum() == 0:
                p.copy_(torch.randn(p.shape, generator=g) * std)
    return model


def replay_hit_rate(env, data_path, windows: int = 60, seed: int = 0) -> float:
    """Fraction of random 25-step windows in which replaying the recorded actions from
    the recorded start state reaches the state 25 later: the env's success test holds
    at some step, as the evaluation protocol counts it (a success ends the episode)."""
    import h5py
    import hdf5plugin  # noqa: F401  (blosc filter)
    import numpy as np

    with h5py.File(data_path) as f:
        state, action = f["state"][()], f["action"][()]
        ep_len, ep_off = f["ep_len"][()], f["ep_offset"][()]
    rng = np.random.default_rng(seed)
    hits = 0
    long_enough = np.flatnonzero(ep_len > 25)  # episodes vary in length
    for _ in range(windows):
        e = rng.choice(long_enough)
        s = ep_off[e] + rng.integers(ep_len[e] - 25)
        env.set_state(state[s])
        env.set_goal_state(state[s + 25])
        reached = env.is_success()
        for t in range(25):
            if reached:
                break
            reached = env.step(action[s + t])[2]
        hits += reached
    return hits / windows


def same_bytes(path_a, path_b, columns=("pixels", "action", "state")) -> bool:
    import h5py
    import hdf5plugin  # noqa: F401

    with h5py.File(path_a) as a, h5py.File(path_b) as b:
        return all(a[c][()].tobytes() == b[c][()].tobytes() for c in columns)

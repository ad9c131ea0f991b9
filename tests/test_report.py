"""Looking at a checkpoint: decoder, decoded rollouts, noise square, GIF marks, the report."""

import copy
import os
import re

import numpy as np
import pytest
import torch
from PIL import Image

from qantara import checkpoint
from qantara.cli import main as cli
from qantara.errors import ConfigError
from qantara.eval.evaluate import write_gif
from qantara.infer.rollout import rollout
from qantara.model.layout import EDGES, PAPER_MODES
from qantara.model.world_model import WorldModel
from qantara.report.browser import find_chromium, missing_images, screenshot
from qantara.report.noise_square import mode_samples, plot_noise_square
from qantara.report.page import build_report
from qantara.report.rollouts import decoded_rollouts, imagine
from qantara.train.loop import step_generator
from qantara.train.objective import compute_losses

from .conftest import randomise_zero_init, tiny_config


def _grads(cfg, batch):
    torch.manual_seed(0)
    model = randomise_zero_init(WorldModel(cfg))
    terms = compute_losses(model, batch, cfg, step_generator(0, 0), len(batch["pixels"]), 0, 1)
    terms["loss"].backward()
    world = [model.encoder, model.predictor]
    return {n: p.grad.clone() for m in world for n, p in m.named_parameters()}, model, terms


def test_the_decoder_never_changes_the_world_models_gradients():
    cfg_on = tiny_config()
    assert cfg_on.objective.w_decoder > 0  # on by default in the presets
    cfg_off = copy.deepcopy(cfg_on)
    cfg_off.objective.w_decoder = 0.0
    g = torch.Generator().manual_seed(1)
    S = cfg_on.encoder.image_size
    batch = {
        "pixels": torch.randint(0, 255, (8, cfg_on.num_frames, S, S, 3), generator=g).to(
            torch.uint8
        ),
        "action": torch.randn(8, cfg_on.num_frames - 1, cfg_on.predictor.action_dim, generator=g),
    }
    on, model_on, terms = _grads(cfg_on, batch)
    off, model_off, _ = _grads(cfg_off, batch)
    assert model_on.decoder is not None and model_off.decoder is None
    assert terms["decoder"] > 0
    assert all(p.grad is not None for p in model_on.decoder.parameters())
    assert on.keys() == off.keys()
    for name in on:
        assert torch.equal(on[name], off[name]), name


def test_noise_square_samples_lie_on_each_modes_edge(tmp_path):
    samples = plot_noise_square(tmp_path / "square.png", PAPER_MODES, clips=200)
    assert (tmp_path / "square.png").stat().st_size > 10_000
    assert set(samples) == set(PAPER_MODES)
    for mode, pts in samples.items():
        assert len(pts) >= 200  # at least the last block of every clip is noisy
        ta, tz = pts[:, 0], pts[:, 1]
        edge = EDGES[mode]
        for tau, spec in ((ta, edge.tau_a), (tz, edge.tau_z)):
            if isinstance(spec, float):
                assert np.all(tau == spec), mode
        if edge.tau_z == "same":
            assert np.array_equal(ta, tz)
        assert not np.any((ta == 1) & (tz == 1))  # clean context is not drawn
    # the same table as training: the uniform ablation fills the interior instead
    interior = mode_samples(("uniform",), clips=200)["uniform"]
    assert np.mean((interior > 0.05) & (interior < 0.95)) > 0.3


def test_gif_frames_are_marked_once_solved(tmp_path):
    frame = np.full((8, 16, 3), 128, np.uint8)  # observation | goal
    episodes = {"cem": [[frame] * 3, [frame] * 3]}
    write_gif(tmp_path / "e.gif", episodes, {"cem": [1, -1]}, scale=2)
    gif = Image.open(tmp_path / "e.gif")
    frames = []
    for i in range(gif.n_frames):
        gif.seek(i)
        frames.append(np.asarray(gif.convert("RGB")).astype(int))
    tile_w = 16 * 2 + 8
    left, right = 110 + 1, 110 + tile_w + 1  # a border pixel of each tile

    def colour(t, x):
        return frames[t][20, x]

    green, red = np.array([40, 170, 60]), np.array([210, 40, 40])
    assert np.abs(colour(0, left) - green).sum() > 100  # not yet solved
    assert np.abs(colour(1, left) - green).sum() < 40  # solved at step 1
    assert np.abs(colour(2, right) - red).sum() < 40  # never solved: red at the end
    assert np.abs(colour(1, right) - red).sum() > 100


def test_rollout_rows_and_the_dataset_action_row_is_the_forward_rollout(tiny_run, tworoom_file):
    model, cfg, norm, _ = checkpoint.load(tiny_run)
    randomise_zero_init(model)
    r = decoded_rollouts(model, cfg, norm, tworoom_file, episodes=2, steps=4, seed=3)
    assert list(r["rows"]) == ["truth", "encoded", "demo", "bc", "video_inverse"]
    S = cfg.encoder.image_size
    for name, img in r["rows"].items():
        assert img.shape == (2, 5, S, S, 3) and img.dtype == np.uint8, name
    assert all(len(v) == 4 for v in r["latent_mse_per_step"].values())
    # with K = 1 the forward call is deterministic: feeding the dataset actions one block
    # at a time equals one rollout of all of them
    cfg.plan.state_steps = 1
    z0 = torch.randn(2, cfg.encoder.latent_dim)
    tokens = torch.randn(2, 4, cfg.predictor.action_dim)
    with torch.no_grad():
        steps = imagine(model, cfg, z0, "demo", tokens, seed=0)
        direct = rollout(
            model.predictor,
            z0[:, None],
            z0.new_zeros(2, 0, tokens.shape[-1]),
            tokens,
            1,
            cfg.objective.gamma,
            cfg.plan.history,
            cached=False,
        )
    torch.testing.assert_close(steps[:, -1], direct, atol=1e-5, rtol=1e-5)
    # BC and video-inverse make their own actions: their rollouts differ from the demo's
    assert not np.array_equal(r["rows"]["bc"][:, 1:], r["rows"]["demo"][:, 1:])


def test_rollouts_cli_writes_a_png_and_refuses_a_checkpoint_without_decoder(
    tiny_run, tworoom_file, tmp_path, capsys
):
    out = tmp_path / "roll.png"
    args = ["rollouts", "--checkpoint", str(tiny_run), "--data", str(tworoom_file)]
    assert cli([*args, "--out", str(out), "--episodes", "2", "--steps", "3"]) == 0
    assert Image.open(out).size[0] > 300
    cfg = tiny_config()
    cfg.objective.w_decoder = 0.0
    model = WorldModel(cfg)
    _, _, norm, _ = checkpoint.load(tiny_run)
    with pytest.raises(ConfigError, match="no decoder"):
        decoded_rollouts(model, cfg, norm, tworoom_file)


def test_report_page_renders_in_headless_chromium(tiny_run, tworoom_file, tmp_path):
    if find_chromium() is None:
        if os.environ.get("QANTARA_REQUIRE_BROWSER"):
            pytest.fail("QANTARA_REQUIRE_BROWSER is set but no chromium is installed")
        pytest.skip("no chromium (the Debian package); .ci/run installs it")
    res = tmp_path / "eval.json"
    rc = cli(
        [
            "eval", "--checkpoint", str(tiny_run), "--data", str(tworoom_file),
            "--episodes", "2", "--out", str(res), "--gif", str(tmp_path / "ep.gif"),
            "--plan.candidates", "16", "--plan.elites", "4", "--plan.iterations", "1",
            "--latency-episodes", "0",
        ]
    )  # fmt: skip
    assert rc == 0
    index = build_report(tiny_run, [res], tmp_path / "report", tworoom_file)
    page = index.read_text()
    images = re.findall(r"src='([^']+)'", page)
    assert {"losses.png", "noise-square.png", "rollouts.png", "episodes-0.gif"} <= set(images)
    assert missing_images(index) == []
    assert "<script" not in page and "http" not in page  # nothing fetched from anywhere
    seen = screenshot(index, tmp_path / "shot.png")
    assert seen["complaints"] == [] and seen["broken_images"] == []
    assert seen["pixel_std"] > 10  # not blank
    assert seen["dark_fraction"] > 0.01  # text and figures drew something dark
    # a missing image is caught, by the file check and by the browser
    (index.parent / "losses.png").unlink()
    assert missing_images(index) == ["losses.png"]
    assert screenshot(index, tmp_path / "shot2.png")["broken_images"] == ["losses.png"]

"""The baselines in the same pipeline: LeWM's predictor and goal-conditioned BC."""

import json

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest
import torch

from qantara import checkpoint
from qantara.cli import main as cli
from qantara.config import preset
from qantara.data.clips import ClipDataset
from qantara.errors import ConfigError
from qantara.infer.policy import Policy
from qantara.model.baselines import lewm_rollout
from qantara.model.world_model import WorldModel
from qantara.train.loop import step_generator, train
from qantara.train.objective import baseline_losses

from .conftest import randomise_zero_init, tiny_config


def test_gcbc_is_sized_like_qantara_and_lewm_as_its_release():
    for scale in ("cpu", "paper"):
        ours = WorldModel(preset(scale)).num_parameters()["predictor"]
        cfg = preset(scale, "gcbc")
        assert cfg.model == "gcbc" and cfg.encoder == preset(scale).encoder
        n = WorldModel(cfg).num_parameters()["predictor"]
        assert 0.85 < n / ours < 1.15, (scale, n, ours)
        assert preset(scale, "lewm").encoder == preset(scale).encoder
    lewm = preset("paper", "lewm")
    assert lewm.train.lr == 5e-5 and lewm.train.batch_size == 128
    p = lewm.predictor
    assert (p.depth, p.heads, p.head_dim, p.mlp_dim, p.dropout) == (6, 16, 64, 2048, 0.1)
    assert preset("cpu", "lewm").predictor.depth == 4  # scaled as Qantara's 6 -> 4


def test_lewm_paper_parameter_count_is_the_release_configs():
    """Counted from the release's structure: per block an AdaLN Linear(W, 6W), an attention
    (affine LayerNorm, qkv without bias, out Linear), a feed-forward (affine LayerNorm,
    two Linears); positions (1, frames, W); a final affine LayerNorm; the action Embedder
    (Conv1d k=1, Linear to 4W, Linear to W); the BatchNorm projector."""
    cfg = preset("paper", "lewm")
    p, frames = cfg.predictor, cfg.num_frames - 1
    W, inner, A, H = p.width, p.heads * p.head_dim, p.action_dim, p.head_hidden
    ada = W * 6 * W + 6 * W
    attn = 2 * W + W * 3 * inner + inner * W + W
    ffn = 2 * W + W * p.mlp_dim + p.mlp_dim + p.mlp_dim * W + W
    predictor = p.depth * (ada + attn + ffn) + frames * W + 2 * W
    embedder = A * A + A + A * 4 * W + 4 * W + 4 * W * W + W
    projector = W * H + H + 2 * H + H * p.latent_dim + p.latent_dim
    assert round(predictor / 1e6, 1) == 10.8 and round(embedder / 1e6, 2) == 0.16
    assert round(projector / 1e6, 2) == 0.79
    net = WorldModel(cfg).predictor
    count = lambda m: sum(t.numel() for t in m.parameters())  # noqa: E731
    assert count(net.action_emb) == embedder
    assert count(net.head) == projector
    assert count(net) - count(net.action_emb) - count(net.head) == predictor
    assert isinstance(net.z_in, torch.nn.Identity)  # the release works at the latent's width


def test_lewm_predictor_is_frame_causal():
    torch.manual_seed(0)
    cfg = tiny_config("lewm")
    pred = randomise_zero_init(WorldModel(cfg).predictor).eval()
    z = torch.randn(4, 3, cfg.predictor.latent_dim)
    a = torch.randn(4, 3, cfg.predictor.action_dim)
    out = pred(z, a)
    z2, a2 = z.clone(), a.clone()
    z2[:, 2] += 3.0
    a2[:, 2] += 3.0
    out2 = pred(z2, a2)
    torch.testing.assert_close(out[:, :2], out2[:, :2])  # earlier predictions unchanged
    assert not torch.allclose(out[:, 2], out2[:, 2])
    # the rollout keeps at most `history` latents and feeds predictions back
    z_h = lewm_rollout(pred, z[:, :1], a[:, :0], torch.randn(4, 5, a.shape[-1]), history=3)
    assert z_h.shape == (4, cfg.predictor.latent_dim) and torch.isfinite(z_h).all()


class _Oracle(torch.nn.Module):
    """A 'predictor' that returns the true next latents."""

    def __init__(self, z_next):
        super().__init__()
        self.z_next = z_next

    def forward(self, z, actions):
        assert z.shape == self.z_next.shape and actions.shape[:2] == z.shape[:2]
        return self.z_next


def test_lewm_teacher_forced_loss_is_zero_for_a_predictor_returning_the_next_latent():
    cfg = tiny_config("lewm")
    cfg.objective.w_decoder = 0.0
    model = WorldModel(cfg)
    z = torch.randn(6, cfg.num_frames, cfg.predictor.latent_dim)
    batch = {"action": torch.randn(6, cfg.num_frames - 1, cfg.predictor.action_dim)}
    model.predictor = _Oracle(z[:, 1:])
    terms = baseline_losses(model, z, batch, cfg, step_generator(0, 0), 1)
    assert terms["loss_z"] == 0
    model.predictor = _Oracle(z[:, :-1])  # the current latent instead: a positive loss
    assert baseline_losses(model, z, batch, cfg, step_generator(0, 0), 1)["loss_z"] > 0


def test_gcbc_goals_lie_1_to_25_steps_ahead_at_the_distances_evaluation_queries(tworoom_file):
    ds = ClipDataset(tworoom_file, num_frames=4, frameskip=5, goal_after=25)
    with h5py.File(tworoom_file) as f:
        pixels, ep_idx = f["pixels"][()], f["ep_idx"][()]
    offsets = ds.goal_offsets(2000, np.random.default_rng(0))
    assert set(offsets.tolist()) == {5, 10, 15, 20, 25}  # uniform over the query distances
    assert abs(np.mean(offsets == 5) - 0.2) < 0.04
    idx = np.random.default_rng(1).choice(len(ds), 20, replace=False)
    b = ds.batch(idx, offsets[:20])
    for k, i in enumerate(idx):
        goal = ds.starts[i] + 2 * 5 + offsets[k]
        assert ep_idx[goal] == ep_idx[ds.starts[i]]
        np.testing.assert_array_equal(b["goal_pixels"][k].numpy(), pixels[goal])
    with pytest.raises(ValueError, match="goal offsets"):
        ds.batch(idx[:2], [0, 26])


def test_gcbc_context_length_varies_and_every_parameter_learns():
    torch.manual_seed(0)
    cfg = tiny_config("gcbc")
    model = WorldModel(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
    h = cfg.num_frames - 1
    lengths, learnt = [], set()
    forward = model.predictor.forward

    def spy(zc, a, goal):
        lengths.append(zc.shape[1])
        return forward(zc, a, goal)

    model.predictor.forward = spy
    for step in range(12):  # AdaLN-zero gates open after the first update
        z = model.encode(torch.randint(0, 255, (8, h + 2, 16, 16, 3), dtype=torch.uint8))
        batch = {"action": torch.randn(8, h, cfg.predictor.action_dim)}
        terms = baseline_losses(model, z, batch, cfg, step_generator(3, step), 1)
        opt.zero_grad()
        terms["loss"].backward()
        if step >= 2:  # a context of one latent reads no action token: over steps, all learn
            learnt |= {
                n
                for n, q in model.predictor.named_parameters()
                if q.grad is not None and q.grad.abs().sum() > 0
            }
        opt.step()
    assert set(lengths) == set(range(1, h + 1))  # 1, 2 and 3 context latents
    every = {n for n, _ in model.predictor.named_parameters()}
    assert learnt == every, every - learnt


def test_gcbc_goal_is_25_steps_after_the_current_frame_in_the_same_episode(tworoom_file):
    ds = ClipDataset(tworoom_file, num_frames=4, frameskip=5, goal_after=25)
    with h5py.File(tworoom_file) as f:
        pixels, ep_idx = f["pixels"][()], f["ep_idx"][()]
    idx = np.random.default_rng(0).choice(len(ds), 20, replace=False)
    b = ds.batch(idx)
    for k, i in enumerate(idx):
        s = ds.starts[i]
        current, goal = s + 2 * 5, s + 2 * 5 + 25
        assert ep_idx[goal] == ep_idx[s]
        np.testing.assert_array_equal(b["pixels"][k, 2].numpy(), pixels[current])
        np.testing.assert_array_equal(b["goal_pixels"][k].numpy(), pixels[goal])
    assert len(ds) < len(ClipDataset(tworoom_file, 4, 5))  # clips without a goal left out


@pytest.mark.parametrize(
    "model, serves, refused",
    [("lewm", ["cem"], "bc"), ("gcbc", ["gcbc"], "cem")],
)
def test_baselines_train_load_act_and_refuse_other_paradigms(
    model, serves, refused, tworoom_file, tmp_path
):
    cfg = tiny_config(model)
    cfg.train.steps = 4
    run = tmp_path / model
    summary = train(tworoom_file, cfg, run, progress=False)
    assert np.isfinite(summary["last"]["loss"])
    loaded, lcfg, norm, _ = checkpoint.load(run)
    assert lcfg.model == model
    with pytest.raises(
        ConfigError, match=f"a {model} checkpoint serves {serves[0]}, not '{refused}'"
    ):
        Policy(loaded, lcfg, norm, refused)
    S = cfg.encoder.image_size
    obs = np.zeros((2, S, S, 3), np.uint8)
    policy = Policy(loaded, lcfg, norm, serves[0], -np.ones(2), np.ones(2))
    act = policy.act(obs, goal=obs)
    assert act.shape == (2, 2) and np.isfinite(act).all()
    lcfg.plan.precision = "bf16"  # what plan.precision auto picks on CUDA and AMX CPUs
    bf16 = Policy(loaded, lcfg, norm, serves[0], -np.ones(2), np.ones(2))
    assert np.isfinite(bf16.act(obs, goal=obs)).all()
    # eval --paradigm all runs what the checkpoint serves
    out = tmp_path / f"{model}.json"
    rc = cli(
        [
            "eval", "--checkpoint", str(run), "--data", str(tworoom_file), "--episodes", "2",
            "--out", str(out), "--plan.candidates", "16", "--plan.elites", "4",
            "--plan.iterations", "1", "--latency-episodes", "0",
        ]
    )  # fmt: skip
    assert rc == 0
    assert list(json.loads(out.read_text())["paradigms"]) == serves

import numpy as np
import pytest
import torch

from qantara.config import Config, preset
from qantara.config.flags import parse_flags
from qantara.errors import ConfigError
from qantara.model.layout import EDGES
from qantara.model.sigreg import random_projections, sigreg
from qantara.model.world_model import WorldModel

from .conftest import randomise_zero_init, tiny_config


def test_paper_preset_parameter_counts():
    m = WorldModel(preset("paper"))
    n = m.num_parameters()
    assert abs(n["total"] - 21.5e6) / 21.5e6 < 0.03
    assert n["predictor"] == pytest.approx(15.25e6, rel=0.01)
    assert n["encoder"] == pytest.approx(5.50e6 + 0.79e6, rel=0.01)
    single = parse_flags(preset("paper"), ["--predictor.split_attention", "False"], "t")
    assert WorldModel(single).num_parameters()["predictor"] == pytest.approx(11.7e6, rel=0.02)


def test_an_env_changes_only_its_measured_keys_of_the_cpu_preset():
    from qantara.config import ENV_CPU_OVERRIDES, config_differences

    shared = preset("cpu").to_json()
    assert preset("cpu", env="tworoom").to_json() == shared
    assert preset("paper", env="reacher").to_json() == preset("paper").to_json()
    for env, sections in ENV_CPU_OVERRIDES.items():
        got = {k for k, _, _ in config_differences(shared, preset("cpu", env=env).to_json())}
        assert got == {f"{s}.{k}" for s, kv in sections.items() for k in kv}, env
    assert preset("cpu", env="reacher").objective.w_state == 1.0
    # the baselines keep their own objectives (LeWM w_state 1 and no action loss, GCBC none)
    assert preset("cpu", "gcbc", env="reacher").objective.w_state == 0.0


def test_train_picks_the_preset_of_the_env_its_data_names(tmp_path, monkeypatch):
    import h5py

    from qantara import cli
    from qantara.train import loop

    seen = []
    monkeypatch.setattr(loop, "train", lambda data, cfg, out, **kw: seen.append(cfg) or {})
    for env in ("reacher", "pusht"):
        with h5py.File(tmp_path / f"{env}.h5", "w") as f:
            f.attrs["env"] = env
    out = str(tmp_path / "run")
    assert cli.main(["train", "--data", str(tmp_path / "reacher.h5"), "--out", out]) == 0
    assert cli.main(["train", "--data", str(tmp_path / "pusht.h5"), "--out", out]) == 0
    flag = ["--objective.w_state", "2"]  # a flag still wins over the env's value
    assert cli.main(["train", "--data", str(tmp_path / "reacher.h5"), "--out", out, *flag]) == 0
    assert [c.objective.w_state for c in seen] == [1.0, 3.0, 2.0]


def _inputs(cfg, B=3, n=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    D, A = cfg.predictor.latent_dim, cfg.predictor.action_dim
    return (
        torch.randn(B, n, A, generator=g),
        torch.randn(B, n, D, generator=g),
        torch.rand(B, n, generator=g),
        torch.rand(B, n, generator=g),
        torch.randn(B, n, D, generator=g),
    )


def test_identity_at_initialisation():
    cfg = tiny_config()
    pred = WorldModel(cfg).predictor.eval()
    a, z, ta, tz, z_prev = _inputs(cfg)
    v, z_hat = pred(a, z, ta, tz, z_prev=z_prev)
    assert torch.equal(z_hat, z_prev)  # x_hat = z_t exactly
    assert torch.count_nonzero(v) == 0


def test_a_later_block_never_changes_an_earlier_output():
    cfg = tiny_config()
    pred = randomise_zero_init(WorldModel(cfg).predictor.eval())
    a, z, ta, tz, z_prev = _inputs(cfg)
    v1, z1 = pred(a, z, ta, tz, z_prev=z_prev)
    a2, z2_in = a.clone(), z.clone()
    a2[:, 3] += 5.0
    z2_in[:, 3] += 5.0
    v2, z2 = pred(a2, z2_in, ta, tz, z_prev=z_prev)
    torch.testing.assert_close(v1[:, :3], v2[:, :3])
    torch.testing.assert_close(z1[:, :3], z2[:, :3])
    assert not torch.allclose(z1[:, 3], z2[:, 3])


def test_within_a_block_attention_is_bidirectional():
    cfg = tiny_config()
    pred = randomise_zero_init(WorldModel(cfg).predictor.eval())
    a, z, ta, tz, z_prev = _inputs(cfg)
    _, z1 = pred(a, z, ta, tz, z_prev=z_prev)
    a2 = a.clone()
    a2[:, 2] += 5.0  # the action slot of block 2 informs block 2's state output
    _, z2 = pred(a2, z, ta, tz, z_prev=z_prev)
    assert not torch.allclose(z1[:, 2], z2[:, 2])
    torch.testing.assert_close(z1[:, :2], z2[:, :2])


def test_sigreg_small_on_gaussian_large_on_collapsed():
    g = torch.Generator().manual_seed(0)
    proj = random_projections(16, 64, g)
    gauss = torch.randn(4, 512, 16, generator=g)
    collapsed = torch.ones(4, 512, 16) * 0.3 + 0.01 * torch.randn(4, 512, 16, generator=g)
    small, large = sigreg(gauss, proj).item(), sigreg(collapsed, proj).item()
    assert small < 2.0 and large > 50 * small


def flags(*args):
    return parse_flags(preset("cpu"), list(args), "qantara train")


def test_config_round_trips_and_rejects_bad_values():
    cfg = preset("cpu")
    assert Config.from_json(cfg.to_json()).to_json() == cfg.to_json()
    with pytest.raises(ConfigError, match="Unrecognized options: --objective.gama"):
        flags("--objective.gama", "1")
    with pytest.raises(ConfigError, match="objective.modes"):
        flags("--objective.modes", "forward", "sideways")
    with pytest.raises(ConfigError, match="--objective.gamma: could not convert .* 'abc'"):
        flags("--objective.gamma", "abc")
    c = flags("--objective.modes", "forward", "policy", "--objective.gamma", "0.5")
    assert c.objective.modes == ("forward", "policy") and c.objective.gamma == 0.5
    assert set(EDGES) >= set(c.objective.modes)
    with pytest.raises(ConfigError, match="plan.precision"):
        flags("--plan.precision", "fp8")
    with pytest.raises(ConfigError, match="plan.max_rows"):
        flags("--plan.max_rows", "0")
    assert flags("--plan.precision", "bf16").plan.precision == "bf16"
    assert flags("--plan.iterations", "None").plan.iterations is None
    assert flags("--encoder.cnn_channels", "8", "16").encoder.cnn_channels == (8, 16)


def test_a_config_file_sets_any_subset_of_keys_and_flags_win(tmp_path):
    from qantara.config.flags import merged, read_config_file

    (tmp_path / "c.yaml").write_text("objective:\n  gamma: 0.25\ntrain:\n  lr: 0.002\n")
    base = merged(preset("cpu"), read_config_file(tmp_path / "c.yaml"), "c.yaml")
    assert base.objective.gamma == 0.25 and base.train.lr == 0.002
    assert base.predictor.width == preset("cpu").predictor.width  # the rest: the preset's
    assert parse_flags(base, ["--train.lr", "0.01"], "t").train.lr == 0.01
    (tmp_path / "bad.json").write_text('{"train": {"lr": "fast"}}')
    with pytest.raises(ConfigError, match="bad.json: train.lr must be float, got 'fast'"):
        merged(preset("cpu"), read_config_file(tmp_path / "bad.json"), str(tmp_path / "bad.json"))
    (tmp_path / "broken.yaml").write_text("train: [")
    with pytest.raises(ConfigError, match="broken.yaml: not a readable config file"):
        read_config_file(tmp_path / "broken.yaml")


def test_train_help_lists_every_key_with_its_doc():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "qantara.cli", "train", "--help"],
        capture_output=True,
        text=True,
        # one column of keys (at 200 tyro lays out three and wraps the choices across them)
        env={**__import__("os").environ, "COLUMNS": "100"},
    ).stdout
    assert "--objective.gamma FLOAT" in out and "Brownian-bridge noise scale" in out
    for key in ("train.lr", "plan.candidates", "encoder.cnn_channels", "predictor.depth"):
        assert f"--{key}" in out
    assert "{forward,policy,inverse,video,joint,uniform}" in out.replace(" ", "")


def test_a_wrong_type_on_the_command_line_is_one_line_naming_the_key(tmp_path, capsys):
    from qantara.cli import main

    assert main(["train", "--data", "x.h5", "--out", str(tmp_path), "--train.lr", "fast"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--train.lr" in err and "'fast'" in err


def test_eval_plan_flags_are_typed_and_checked(tmp_path):
    from qantara import checkpoint
    from qantara.cli.eval import plan_from_flags
    from qantara.normaliser import Normaliser

    cfg = preset("cpu").with_action_dim(2).validate()
    norm = Normaliser({"action": np.zeros(2, np.float32)}, {"action": np.ones(2, np.float32)})
    checkpoint.save(tmp_path, WorldModel(cfg), cfg, norm, 1)
    got = plan_from_flags(str(tmp_path), ["--plan.candidates", "100", "--plan.precision", "fp32"])
    assert got == {"candidates": 100, "precision": "fp32"}
    with pytest.raises(ConfigError, match="plan.candidatez"):
        plan_from_flags(str(tmp_path), ["--plan.candidatez", "100"])
    with pytest.raises(ConfigError, match="--plan.candidates: .*'many'"):
        plan_from_flags(str(tmp_path), ["--plan.candidates", "many"])
    with pytest.raises(ConfigError, match="plan.\\* config flags only"):
        plan_from_flags(str(tmp_path), ["--train.lr", "1"])


def test_training_and_inference_attention_paths_agree():
    """Training uses the fused kernel (and its backward), inference the explicit small one."""
    torch.manual_seed(0)
    cfg = tiny_config()
    pred = randomise_zero_init(WorldModel(cfg)).predictor.eval()
    B, n, D, A = 5, 4, cfg.predictor.latent_dim, cfg.predictor.action_dim
    args = (torch.randn(B, n, A), torch.randn(B, n, D), torch.rand(B, n), torch.rand(B, n))
    zp = torch.randn(B, n, D)
    v_train, z_train = pred(*args, z_prev=zp)  # grad enabled: fused path
    with torch.no_grad():
        v_inf, z_inf = pred(*args, z_prev=zp)
    torch.testing.assert_close(v_train.detach(), v_inf, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(z_train.detach(), z_inf, atol=1e-5, rtol=1e-5)
    # the same two paths by name, kernel explicit whatever the grad mode
    with torch.no_grad():
        v_f, z_f = pred.full(*args, z_prev=zp, kernel="fused")
        v_e, z_e = pred.full(*args, z_prev=zp, kernel="explicit")
    torch.testing.assert_close(v_f, v_e, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(z_f, z_e, atol=1e-5, rtol=1e-5)
    # extend: the last block after a cache of the first n - 1 equals the full pass
    ones = torch.ones(1, n - 1)
    with torch.no_grad():
        cache = pred.context_cache(args[0][:, : n - 1], args[1][:, : n - 1], ones)
        ta, tz = args[2][:, -1:], args[3][:, -1:]
        v_x, z_x = pred.extend(
            args[0][:, -1:], args[1][:, -1:], ta, tz, cache, n - 1, z_prev=zp[:, -1:]
        )
        clean = (args[0], args[1], torch.cat([ones.expand(B, -1), ta], 1))
        v_c, z_c = pred.full(*clean, torch.cat([ones.expand(B, -1), tz], 1), zp, "explicit")
    torch.testing.assert_close(v_x[:, 0], v_c[:, -1], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(z_x[:, 0], z_c[:, -1], atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="fused attention kernel takes no cached prefix"):
        pred(args[0][:, -1:], args[1][:, -1:], ta, tz, zp[:, -1:], n - 1, cache, kernel="fused")


def test_sigreg_is_the_trapezoid_over_the_symmetric_range_by_hand():
    """Two samples at +-0.5 on one direction: mean cos = cos(t / 2), mean sin = 0.

    The integral over [-3, 3] with 33 trapezoid knots, folded onto [0, 3]: weight delta at
    t = 0 and t = 3, 2 delta between (delta = 3/16); then x N (= 2) samples."""
    import math

    z = torch.tensor([[[0.5], [-0.5]]])
    proj = torch.ones(1, 1)
    delta = 3 / 16
    total = 0.0
    for k in range(-16, 17):  # the symmetric grid, written out in full
        t = k * delta
        w = delta / 2 if abs(k) == 16 else delta
        total += w * math.exp(-(t**2) / 2) * (math.cos(t / 2) - math.exp(-(t**2) / 2)) ** 2
    expected = 2 * total
    assert sigreg(z, proj).item() == pytest.approx(expected, rel=1e-5)
    # twice the one-sided trapezoid on [0, 3]
    one_sided = sum(
        (delta / 2 if k in (0, 16) else delta)
        * math.exp(-((k * delta) ** 2) / 2)
        * (math.cos(k * delta / 2) - math.exp(-((k * delta) ** 2) / 2)) ** 2
        for k in range(17)
    )
    assert sigreg(z, proj).item() == pytest.approx(2 * 2 * one_sided, rel=1e-5)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("iterations", 0, "plan.iterations must be an integer >= 1"),
        ("candidates", "many", "plan.candidates must be an integer"),
        ("elites", 400, "must not exceed plan.candidates"),
        ("elites", 1, "plan.elites must be >= 2"),
        ("history", 4, "plan.history .4. must be within the training window"),
        ("horizon", 0, "plan.horizon"),
        ("state_steps", 0, "plan.state_steps"),
        ("action_steps", 1.5, "plan.action_steps"),
        ("init_std", 0.0, "plan.init_std must be a number > 0"),
        ("max_rows", 0, "plan.max_rows"),
        ("precision", "fp8", "plan.precision"),
    ],
)
def test_every_plan_value_is_validated_by_name(key, value, message):
    from qantara.config import preset

    cfg = preset("cpu")
    setattr(cfg.plan, key, value)
    with pytest.raises(ValueError, match=message):
        cfg.validate()


def test_bridge_off_with_the_residual_head_is_rejected():
    with pytest.raises(ValueError, match="residual_head=false"):
        flags("--objective.bridge", "False")
    cfg = flags("--objective.bridge", "False", "--predictor.residual_head", "False")
    assert not cfg.objective.bridge and not cfg.predictor.residual_head


def test_plan_defaults_come_from_the_env_table_unless_set():
    from qantara.config import ENV_PLAN_DEFAULTS, PlanConfig

    assert ENV_PLAN_DEFAULTS["pusht"]["iterations"] == 30
    assert PlanConfig().iterations is None
    assert PlanConfig().resolved("pusht").iterations == 30
    for env in ("tworoom", "cube", "reacher", None):
        assert PlanConfig().resolved(env).iterations == 10
    assert PlanConfig(iterations=7).resolved("pusht").iterations == 7


def test_dropout_sits_after_the_output_projection_and_both_mlp_linears(monkeypatch):
    """The release's placement: attention probabilities are never dropped; the attention
    output (after its projection) and each MLP Linear's output are."""
    import torch.nn.functional as F

    cfg = tiny_config()
    cfg.predictor.dropout = 0.5
    pred = randomise_zero_init(WorldModel(cfg).predictor).train()
    seen = []
    real = F.dropout

    def recording(x, p=0.5, training=True, inplace=False):
        seen.append((x.shape[-1], p))
        return real(x, p, training, inplace)

    monkeypatch.setattr(F, "dropout", recording)
    sdpa = F.scaled_dot_product_attention
    monkeypatch.setattr(
        F,
        "scaled_dot_product_attention",
        lambda *a, dropout_p=0.0, **k: (
            sdpa(*a, **k) if dropout_p == 0.0 else pytest.fail("dropout on attention probabilities")
        ),
    )
    a, z, ta, tz, z_prev = _inputs(cfg)
    pred(a, z, ta, tz, z_prev=z_prev)
    W, H = cfg.predictor.width, cfg.predictor.mlp_dim
    per_block = [(W, 0.5), (H, 0.5), (W, 0.5)]  # attention output, after GELU, second Linear
    assert seen == per_block * cfg.predictor.depth


def test_group_norm_runs_in_fp32_under_autocast_and_is_plain_group_norm_otherwise():
    from qantara.model.layers import Float32GroupNorm

    g = torch.Generator().manual_seed(0)
    ours, plain = Float32GroupNorm(8, 16), torch.nn.GroupNorm(8, 16)
    with torch.no_grad():
        ours.weight.normal_(generator=g), ours.bias.normal_(generator=g)
    plain.load_state_dict(ours.state_dict())  # same keys: checkpoints load either way
    x = torch.randn(2, 16, 5, 5, generator=g) * 4 + 10
    assert torch.equal(ours(x), plain(x))
    conv = torch.nn.Conv2d(16, 16, 1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        h = conv(x)
        y = ours(h)
    assert h.dtype == y.dtype == torch.bfloat16
    want = plain(h.float()).bfloat16()
    assert torch.equal(y, want)

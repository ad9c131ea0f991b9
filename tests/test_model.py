import pytest
import torch

from qantara.config import Config, apply_overrides, preset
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
    single = apply_overrides(preset("paper"), ["predictor.split_attention=false"])
    assert WorldModel(single).num_parameters()["predictor"] == pytest.approx(11.7e6, rel=0.02)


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


def test_config_round_trips_and_rejects_bad_values():
    cfg = preset("cpu")
    assert Config.from_json(cfg.to_json()).to_json() == cfg.to_json()
    with pytest.raises(ValueError, match="unknown key"):
        apply_overrides(preset("cpu"), ["objective.gama=1"])
    with pytest.raises(ValueError, match="subset"):
        apply_overrides(preset("cpu"), ["objective.modes=forward,sideways"])
    with pytest.raises(ValueError, match="cannot read"):
        apply_overrides(preset("cpu"), ["objective.gamma=abc"])
    c = apply_overrides(preset("cpu"), ["objective.modes=forward,policy", "objective.gamma=0.5"])
    assert c.objective.modes == ("forward", "policy") and c.objective.gamma == 0.5
    assert set(EDGES) >= set(c.objective.modes)
    with pytest.raises(ValueError, match="plan.precision"):
        apply_overrides(preset("cpu"), ["plan.precision=fp8"])
    with pytest.raises(ValueError, match="plan.max_rows"):
        apply_overrides(preset("cpu"), ["plan.max_rows=0"])
    assert apply_overrides(preset("cpu"), ["plan.precision=bf16"]).plan.precision == "bf16"


def test_eval_plan_overrides_are_typed_and_checked():
    from qantara.eval.cli import parse_plan

    assert parse_plan(["candidates=100", "init_std=0.5", "precision=fp32"]) == {
        "candidates": 100,
        "init_std": 0.5,
        "precision": "fp32",
    }
    with pytest.raises(ValueError, match="key=value"):
        parse_plan(["candidatez=100"])
    with pytest.raises(ValueError, match="cannot read .many. as int"):
        parse_plan(["candidates=many"])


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

import torch

from qantara.config import ObjectiveConfig
from qantara.model.interpolants import bridge_interpolate
from qantara.model.layout import CLEAN, SOURCE
from qantara.train.modes import clean_prefix_mask, sample_mode_taus, tau_chain
from qantara.train.objective import predictor_loss


def g(seed=0):
    return torch.Generator().manual_seed(seed)


def test_prefix_is_clean_and_the_last_block_always_noisy():
    noisy = clean_prefix_mask(2000, 3, g())
    assert noisy[:, -1].all()
    # once noisy, every later block is noisy (the prefix is a prefix)
    assert (noisy[:, 1:].int() >= noisy[:, :-1].int()).all()
    counts = noisy.sum(1).bincount(minlength=4)[1:]
    assert (counts > 500).all()  # K ~ U{1..3}: each prefix length appears


def test_chain_is_monotone_and_one_on_clean_blocks():
    noisy = clean_prefix_mask(1000, 3, g())
    c = tau_chain(noisy, g(1))
    assert (c[:, 1:] <= c[:, :-1] + 1e-7).all()
    assert (c[~noisy] == 1).all() and (c[noisy] < 1).all()
    ind = tau_chain(noisy, g(1), cumulative=False)
    assert not (ind[:, 1:] <= ind[:, :-1] + 1e-7).all()


def test_each_mode_pins_the_right_slots():
    B, T = 500, 3
    for mode, (pa, pz) in {
        "forward": (CLEAN, None),
        "policy": (None, SOURCE),
        "inverse": (None, CLEAN),
        "video": (SOURCE, None),
    }.items():
        ta, tz = sample_mode_taus(mode, B, T, g())
        noisy = clean_prefix_mask(B, T, g())  # same draw order as inside
        for tau, pin in ((ta, pa), (tz, pz)):
            if pin is None:
                assert (tau[noisy] < 1).all() and (tau[noisy] > 0).any()
            else:
                assert (tau[noisy] == pin).all()
            assert (tau[~noisy] == 1).all()
    ta, tz = sample_mode_taus("joint", B, T, g())
    assert torch.equal(ta, tz)
    ta, tz = sample_mode_taus("uniform", B, T, g())
    assert not torch.equal(ta, tz)


def test_bridge_endpoints():
    z0, z1, e = torch.randn(4, 8), torch.randn(4, 8), torch.randn(4, 8)
    torch.testing.assert_close(bridge_interpolate(z0, z1, torch.zeros(4, 1), 1.0, e), z0)
    torch.testing.assert_close(bridge_interpolate(z0, z1, torch.ones(4, 1), 1.0, e), z1)


class Oracle(torch.nn.Module):
    """A predictor that is exact where the loss must look and wrong where it must not."""

    def full(self, a_slots, z_slots, tau_a, tau_z, z_prev=None, kernel=None):
        return self(a_slots, z_slots, tau_a, tau_z, z_prev)  # the uncached path

    def forward(self, a_slots, z_slots, tau_a, tau_z, z_prev=None, **kw):
        self.tau_a, self.tau_z = tau_a, tau_z
        z_hat = self.z_true.clone()
        z_hat[tau_z >= 1] += 100.0  # clean state slots carry no state loss
        v = self.v_true.clone()
        v[tau_a >= 1] += 100.0  # clean action slots carry no action loss
        return v, z_hat


def test_losses_ignore_clean_slots():
    B, T, D, A = 16, 3, 4, 6
    z = torch.randn(B, T + 1, D)
    act = torch.randn(B, T, A)
    cfg = ObjectiveConfig(modes=("forward", "policy", "inverse", "video", "joint"))
    oracle = Oracle()
    M = len(cfg.modes)
    # reproduce the noise the loss will draw, to give the oracle the true targets
    gen = g(3)
    from qantara.train.modes import sample_taus

    sample_taus(cfg.modes, B, T, gen)
    torch.randn(M * B, T, D, generator=gen)
    eps_a = torch.randn(M * B, T, A, generator=gen)
    zr, ar = z.repeat(M, 1, 1), act.repeat(M, 1, 1)
    oracle.z_true = torch.cat([zr[:, :1], zr[:, 1:]], 1)
    oracle.v_true = torch.cat([torch.zeros(M * B, 1, A), ar - eps_a], 1)
    out = predictor_loss(oracle, z, act, cfg, g(3))
    assert out["loss_z"].item() == 0.0 and out["loss_a"].item() == 0.0
    # and the loss does look at noisy slots
    oracle.z_true = oracle.z_true + 1.0
    assert predictor_loss(oracle, z, act, cfg, g(3))["loss_z"].item() > 0.5


def test_forward_only_has_no_action_loss_inverse_only_no_state_loss():
    B, T, D, A = 8, 3, 4, 6
    z, act = torch.randn(B, T + 1, D), torch.randn(B, T, A)
    oracle = Oracle()
    oracle.z_true = torch.randn(B, T + 1, D)
    oracle.v_true = torch.randn(B, T + 1, A)
    out = predictor_loss(oracle, z, act, ObjectiveConfig(modes=("forward",)), g())
    assert out["loss_a"].item() == 0.0 and out["loss_z"].item() > 0
    out = predictor_loss(oracle, z, act, ObjectiveConfig(modes=("inverse",)), g())
    assert out["loss_z"].item() == 0.0 and out["loss_a"].item() > 0


def test_matched_compute_cycles_a_small_mode_set_over_five_replicas():
    """The ablations' rule: compute per step fixed at 5 replicas, replica r training
    modes[r % len(modes)]."""
    cfg = ObjectiveConfig(modes=("forward", "policy"), replicas=5)
    assert cfg.replica_modes() == ("forward", "policy", "forward", "policy", "forward")
    assert ObjectiveConfig(modes=("uniform",), replicas=5).replica_modes() == ("uniform",) * 5
    assert ObjectiveConfig().replica_modes() == ObjectiveConfig().modes  # the default: one each
    B, T, D, A = 4, 3, 4, 6
    z, act = torch.randn(B, T + 1, D), torch.randn(B, T, A)
    oracle = Oracle()
    oracle.z_true = torch.randn(5 * B, T + 1, D)
    oracle.v_true = torch.randn(5 * B, T + 1, A)
    seen = []
    real_full = oracle.full

    def spy(a, *args, **kw):
        seen.append(a.shape[0])
        return real_full(a, *args, **kw)

    oracle.full = spy
    predictor_loss(oracle, z, act, cfg, g())
    assert seen == [5 * B]  # the predictor batch of the 5-mode recipe

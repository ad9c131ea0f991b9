import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from qantara.errors import ConfigError
from qantara.eval import protocol
from qantara.eval.protocol import run_episodes, sample_starts
from qantara.infer.cem import cem
from qantara.infer.policy import PARADIGMS, Policy, inference_dtype, predictor_in
from qantara.infer.rollout import (
    Context,
    bc_actions,
    build_cache,
    euler_actions,
    rollout,
    video_inverse_actions,
)
from qantara.model.world_model import WorldModel
from qantara.normaliser import Normaliser

from .conftest import randomise_zero_init, tiny_config


def test_cem_finds_the_minimum_of_a_quadratic():
    target = torch.tensor([[0.5, -1.0], [2.0, 0.3], [-0.7, 0.0]])  # (H=3, A=2)
    other = target + 1.0

    def cost(c):  # (E, N, H, A) -> (E, N); episode 1 has another minimum
        t = torch.stack([target, other])[:, None]
        return (c - t).pow(2).sum((-1, -2))

    mean, best = cem(
        cost,
        2,
        3,
        2,
        candidates=200,
        elites=20,
        iterations=15,
        init_std=1.0,
        generator=torch.Generator().manual_seed(0),
    )
    torch.testing.assert_close(mean[0], target, atol=2e-2, rtol=0)
    torch.testing.assert_close(mean[1], other, atol=2e-2, rtol=0)
    assert (best < 1e-3).all()


class Spy(torch.nn.Module):
    """A stand-in predictor: constant action velocity, records what the target block sees."""

    def __init__(self, A=4, D=3, velocity=0.25, z_shift=2.0):
        super().__init__()
        self.cfg = type("C", (), {"action_dim": A, "latent_dim": D})()
        self.v, self.shift, self.calls = velocity, z_shift, []

    def full(self, a_slots, z_slots, tau_a, tau_z, z_prev=None, kernel=None, only=None):
        self.only = only  # which output the caller asked for
        v, z = self(a_slots, z_slots, tau_a, tau_z, z_prev)  # the uncached path
        return (None if only == "state" else v), (None if only == "action" else z)

    def forward(self, a_slots, z_slots, tau_a, tau_z, z_prev=None, **kw):
        self.calls.append(
            {
                "z_in": z_slots[:, -1].clone(),
                "tau_a": tau_a[:, -1].clone(),
                "tau_z": tau_z[:, -1].clone(),
                "a_in": a_slots[:, -1].clone(),
            }
        )
        v = torch.full(a_slots.shape, self.v)
        return v, z_prev + self.shift


def _ctx(R=2, D=3, A=4):
    return Context(torch.randn(R, 2, D), torch.randn(R, 1, A))


@pytest.mark.parametrize("K", [1, 2, 4, 8])
def test_k_euler_steps_integrate_a_constant_velocity_exactly(K):
    spy, ctx = Spy(), _ctx()
    noise = torch.randn(2, 4)
    a = euler_actions(spy, ctx, ctx.z[:, -1], 0.0, K, noise)
    torch.testing.assert_close(a, noise + 0.25)
    assert [c["tau_a"][0].item() for c in spy.calls] == pytest.approx([k / K for k in range(K)])


def test_bc_holds_the_state_slot_at_z_t_with_tau_z_zero():
    spy, ctx = Spy(), _ctx()
    bc_actions(spy, ctx, 2, torch.zeros(2, 4))
    for c in spy.calls:
        torch.testing.assert_close(c["z_in"], ctx.z[:, -1])
        assert (c["tau_z"] == 0).all()


def test_video_inverse_feeds_the_predicted_latent_at_tau_z_one():
    spy, ctx = Spy(), _ctx()
    noise, video_noise = torch.randn(2, 4), torch.randn(2, 4)
    a, z_hat = video_inverse_actions(spy, ctx, 2, noise, video_noise)
    first, rest = spy.calls[0], spy.calls[1:]
    assert (first["tau_a"] == 0).all() and (first["tau_z"] == 0).all()
    torch.testing.assert_close(first["a_in"], video_noise)  # the action slot is pure noise
    torch.testing.assert_close(z_hat, ctx.z[:, -1] + 2.0)
    assert len(rest) == 2
    for c in rest:
        torch.testing.assert_close(c["z_in"], z_hat)
        assert (c["tau_z"] == 1).all()
    torch.testing.assert_close(a, noise + 0.25 * 2 / 2)


def _random_model(seed=0):
    torch.manual_seed(seed)
    cfg = tiny_config()
    model = randomise_zero_init(WorldModel(cfg)).eval()
    return model, cfg


@pytest.mark.parametrize("history, steps", [(1, 1), (2, 3), (3, 4)])
def test_cached_and_full_rollouts_agree(history, steps):
    model, cfg = _random_model()
    pred = model.predictor
    R, H, A, D = 6, 5, cfg.predictor.action_dim, cfg.predictor.latent_dim
    g = torch.Generator().manual_seed(1)
    z = torch.randn(R, history, D, generator=g)
    a = torch.randn(R, history - 1, A, generator=g)
    acts = torch.randn(R, H, A, generator=g)
    xi = torch.randn(H, max(steps - 1, 0), R, D, generator=g)
    with torch.no_grad():
        full = rollout(pred, z, a, acts, steps, 1.0, 3, xi=xi, cached=False)
        cached = rollout(pred, z, a, acts, steps, 1.0, 3, xi=xi, cached=True)
        shared = rollout(
            pred, z, a, acts, steps, 1.0, 3, xi=xi, cached=True, cache=build_cache(pred, z, a)
        )
    torch.testing.assert_close(cached, full, atol=1e-5, rtol=0)
    torch.testing.assert_close(shared, full, atol=1e-5, rtol=0)


def _norm(A):
    return Normaliser({"action": np.zeros(A, np.float32)}, {"action": np.ones(A, np.float32)})


@pytest.mark.parametrize("state_steps", [1, 2, 4])  # K = 1: no bridge noise between steps
def test_cached_and_full_cem_give_the_same_plan_and_elites(state_steps):
    model, cfg = _random_model(1)
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 32, 5, 3
    cfg.plan.state_steps = state_steps
    px = torch.randint(0, 255, (3, 64, 64, 3), dtype=torch.uint8).numpy()
    goal = torch.randint(0, 255, (3, 64, 64, 3), dtype=torch.uint8).numpy()
    plans = []
    for cached in (True, False):
        pol = Policy(model, cfg, _norm(2), "cem", cached=cached)
        pol.reset(3, seed=4)
        pol.act(px, goal)
        plans.append(pol.executed)
    torch.testing.assert_close(plans[0], plans[1], atol=1e-5, rtol=0)


def test_policy_queues_and_clips_for_every_paradigm():
    model, cfg = _random_model(2)
    px = np.random.default_rng(0).integers(0, 255, (2, 64, 64, 3), dtype=np.uint8)
    for name, replan in (("cem", 25), ("bc", 5), ("video_inverse", 5)):
        pol = Policy(model, cfg, _norm(2), name, action_low=[-0.1, -0.1], action_high=[0.1, 0.1])
        pol.reset(2, seed=0)
        calls = 0
        for _ in range(30):
            if not pol.queue:
                calls += 1
            a = pol.act(px, px)
            assert a.shape == (2, 2) and np.abs(a).max() <= 0.1 + 1e-7
        assert calls == -(-30 // replan)
    with pytest.raises(ValueError, match="needs goal_pixels"):
        Policy(model, cfg, _norm(2), "cem").act(px)
    with pytest.raises(ValueError, match="unknown paradigm"):
        Policy(model, cfg, _norm(2), "dance")


def test_protocol_starts_leave_room_for_the_goal():
    ep_len = np.array([30, 26, 100, 10])
    ep_off = np.concatenate([[0], np.cumsum(ep_len)[:-1]])
    st = sample_starts(ep_len, ep_off, 2000, seed=0)
    assert (st.step <= ep_len[st.episode] - 26).all()
    assert (st.goal_rows == st.rows + 25).all()
    assert (st.rows == ep_off[st.episode] + st.step).all()
    assert 3 not in st.episode  # too short for a 25-step goal
    assert set(st.episode) == {0, 1, 2}


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_latency_is_measured_per_env_step(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(protocol.time, "perf_counter", clock)

    class Chunked:  # costs 40 ms per call, one call every 5 steps: 8 ms per step
        queue = []

        def reset(self, n, seed=0):
            self.n, self.left = n, 0

        def act(self, px, goal, active=None):
            if self.left == 0:
                clock.t += 0.040
                self.left = 5
            self.left -= 1
            return np.zeros((self.n, 2), np.float32)

    n = 4
    data = {
        "start_state": np.full((n, 2), 20.0),
        "goal_state": np.full((n, 2), 50.0),
        "goal_pixels": np.zeros((n, 64, 64, 3), np.uint8),
        "image_size": 64,
    }
    r = run_episodes("tworoom", Chunked(), data, seed=0, progress=False)
    assert r["ms_per_lockstep"] == pytest.approx(8.0)
    assert r["ms_per_step"] == pytest.approx(8.0 / n)
    assert not r["success"].any() and not r["started_solved"].any()


@pytest.mark.parametrize("paradigm", ["cem", "bc", "video_inverse"])
def test_tokens_do_not_depend_on_other_episodes_or_on_the_row_cap(paradigm):
    """Solved episodes drop out of planning; that must not change anyone else's plan."""
    model, cfg = _random_model(3)
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 16, 4, 2
    p = PARADIGMS[paradigm](model, cfg.plan, cached=True)
    E, D, A = 4, cfg.predictor.latent_dim, cfg.predictor.action_dim
    g0 = torch.Generator().manual_seed(5)
    z = torch.randn(E, 2, D, generator=g0)
    a = torch.randn(E, 1, A, generator=g0)
    goal = torch.randn(E, D, generator=g0)
    if paradigm == "cem":
        z, a = z[:, :1], a[:, :0]
    active = torch.tensor([True, False, True, True])
    with torch.no_grad():
        everyone = p.tokens(z, a, goal, torch.Generator().manual_seed(9))
        some = p.tokens(z, a, goal, torch.Generator().manual_seed(9), active=active)
        cfg.plan.max_rows = cfg.plan.candidates  # one episode per predictor call
        capped = p.tokens(z, a, goal, torch.Generator().manual_seed(9), active=active)
    torch.testing.assert_close(some[active], everyone[active], atol=1e-5, rtol=0)
    torch.testing.assert_close(capped, some, atol=1e-5, rtol=0)
    assert (some[~active] == 0).all()
    with torch.no_grad():
        nobody = p.tokens(z, a, goal, torch.Generator(), active=torch.zeros(E, dtype=torch.bool))
    assert nobody.shape == everyone.shape and (nobody == 0).all()


def test_solved_episodes_are_no_longer_planned_or_stepped():
    model, cfg = _random_model(4)
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 8, 2, 1
    seen = []

    class Recording(Policy):
        def act(self, px, goal=None, active=None):
            seen.append(active.copy())
            return super().act(px, goal, active=active)

    n = 3
    data = {  # episode 0 starts on its goal; the others far from it
        "start_state": np.array([[50.0, 50.0], [20.0, 20.0], [20.0, 20.0]]),
        "goal_state": np.full((n, 2), 50.0),
        "goal_pixels": np.zeros((n, 64, 64, 3), np.uint8),
        "image_size": 64,
    }
    pol = Recording(model, cfg, _norm(2), "cem")
    r = run_episodes("tworoom", pol, data, seed=0, budget=6, progress=False)
    assert r["started_solved"].tolist() == [True, False, False]
    assert all(s.tolist()[0] is False for s in seen) and len(seen) == 6
    assert r["env_steps"] == sum(int(s.sum()) for s in seen)


def test_bf16_inference_copies_the_predictor_and_stays_close():
    model, cfg = _random_model(5)
    assert inference_dtype("fp32") == torch.float32 and inference_dtype("bf16") == torch.bfloat16
    assert inference_dtype("auto", "cuda") == torch.bfloat16
    with pytest.raises(ValueError, match="precision"):
        inference_dtype("fp8")
    pred16 = predictor_in(model, torch.bfloat16)
    assert next(model.predictor.parameters()).dtype == torch.float32  # the model is untouched
    R, D, A = 8, cfg.predictor.latent_dim, cfg.predictor.action_dim
    g = torch.Generator().manual_seed(0)
    z, acts = torch.randn(R, 1, D, generator=g), torch.randn(R, 3, A, generator=g)
    xi = torch.randn(3, 1, R, D, generator=g)
    with torch.no_grad():
        ref = rollout(model.predictor, z, z.new_zeros(R, 0, A), acts, 2, 1.0, 3, xi=xi)
        low = rollout(pred16, z, z.new_zeros(R, 0, A), acts, 2, 1.0, 3, xi=xi)
    # the residual anchor keeps the latents' fp32: only the head's delta is bf16
    assert low.dtype == torch.float32
    err = (low - ref).norm() / ref.norm()
    assert err < 0.03, err


def test_a_bf16_copy_adds_its_delta_to_the_fp32_anchor_unrounded():
    model, cfg = _random_model(9)
    pred16 = predictor_in(model, torch.bfloat16)
    last = [m for m in pred16.state_head.modules() if isinstance(m, torch.nn.Linear)][-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)  # delta = 0: z_hat must be z_t itself, to the last bit
    R, D, A = 4, cfg.predictor.latent_dim, cfg.predictor.action_dim
    z = torch.randn(R, 1, D, generator=torch.Generator().manual_seed(1)) * 3 + 0.1234567
    assert not torch.equal(z.bfloat16().float(), z)  # bf16 would round these
    with torch.no_grad():
        zh = rollout(pred16, z, z.new_zeros(R, 0, A), torch.randn(R, 1, A), 1, 1.0, 3)
    assert zh.dtype == torch.float32 and torch.equal(zh, z[:, 0])


def test_auto_precision_keeps_one_row_paradigms_in_fp32_on_cpu():
    model, cfg = _random_model(6)
    cfg.plan.precision = "auto"
    for name in ("bc", "video_inverse"):
        assert Policy(model, cfg, _norm(2), name).dtype == torch.float32
    cem_dtype = Policy(model, cfg, _norm(2), "cem").dtype
    assert cem_dtype == inference_dtype("auto", "cpu")


@pytest.mark.parametrize("amx, avx512_bf16", [(False, False), (True, False), (False, True)])
def test_auto_precision_takes_bf16_for_cem_only_on_cpus_with_amx(monkeypatch, amx, avx512_bf16):
    # AVX512-BF16 alone (an AMD EPYC) keeps fp32: bf16 is a named option there
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16, raising=False)
    want = torch.bfloat16 if amx else torch.float32
    assert inference_dtype("auto", "cpu", large_calls=True) == want
    assert inference_dtype("auto", "cpu", large_calls=False) == torch.float32  # BC's one row
    assert inference_dtype("bf16", "cpu") == torch.bfloat16  # a named precision always wins


def test_cached_and_full_cem_pick_the_same_elites_every_iteration(monkeypatch):
    import qantara.infer.policy as policy_mod

    model, cfg = _random_model(7)
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 24, 5, 3
    E, D, A = 3, cfg.predictor.latent_dim, cfg.predictor.action_dim
    g0 = torch.Generator().manual_seed(2)
    z, goal = torch.randn(E, 1, D, generator=g0), torch.randn(E, D, generator=g0)
    costs = {}
    for cached in (True, False):
        seen = costs[cached] = []

        def recording_cem(cost, *args, seen=seen, **kw):
            def record(c):
                out = cost(c)
                seen.append(out)
                return out

            return cem(record, *args, **kw)

        monkeypatch.setattr(policy_mod, "cem", recording_cem)
        p = PARADIGMS["cem"](model, cfg.plan, cached=cached)
        with torch.no_grad():
            p.tokens(z, z.new_zeros(E, 0, A), goal, torch.Generator().manual_seed(3))
    assert len(costs[True]) == cfg.plan.iterations
    for c_cached, c_full in zip(costs[True], costs[False]):
        torch.testing.assert_close(c_cached, c_full, atol=1e-5, rtol=1e-6)
        elites = [
            c.topk(cfg.plan.elites, dim=1, largest=False).indices.sort(1).values
            for c in (c_cached, c_full)
        ]
        assert torch.equal(*elites)


def test_bf16_copy_keeps_time_embedding_and_rope_tables_in_float32():
    model, _ = _random_model(8)
    p32, p16 = model.predictor, predictor_in(model, torch.bfloat16)
    assert p16.time_emb.freqs.dtype == p16.rope.inv_freq.dtype == torch.float32
    tau = torch.tensor([0.0, 1 / 3, 0.5, 0.7311, 1.0])
    assert torch.equal(p16.time_emb.sinusoid(tau), p32.time_emb.sinusoid(tau))
    pos = torch.arange(8)
    torch.testing.assert_close(p16.rope.angles(pos), p32.rope.angles(pos), rtol=0, atol=0)
    # the embedding itself then differs only by its bf16 matmuls
    e32, e16 = p32.time_emb(tau), p16.time_emb(tau).float()
    assert ((e16 - e32).norm() / e32.norm()) < 0.02


def test_cem_refits_the_std_with_the_unbiased_estimator():
    g = torch.Generator().manual_seed(0)
    noises = [torch.randn(1, 8, 2, 1, generator=g) for _ in range(2)]
    seen = []

    def cost(c):
        seen.append(c.clone())
        return c.pow(2).sum((-1, -2))

    draws = iter(noises)
    cem(cost, 1, 2, 1, 8, 3, 2, 1.0, g, sample=lambda shape, gen: next(draws))
    first = seen[0]
    elite = first[0, cost(first)[0].topk(3, largest=False).indices]
    mean, std = elite.mean(0), elite.std(0, unbiased=True)
    expected = mean + std * noises[1][0]
    expected[0] = mean
    torch.testing.assert_close(seen[1][0], expected)


class ContextSpy(PARADIGMS["bc"]):
    """BC that records the context window it is given."""

    seen = []

    def _tokens(self, z, a, z_goal, g, rows):
        ContextSpy.seen.append((z.clone(), a.clone()))
        return torch.full((len(rows), 1, a.shape[-1]), 5.0)  # far outside the bounds


def test_goal_blind_context_is_three_latents_and_the_executed_actions(monkeypatch):
    import qantara.infer.policy as policy_mod

    model, cfg = _random_model(9)
    monkeypatch.setitem(policy_mod.PARADIGMS, "bc", ContextSpy)
    ContextSpy.seen.clear()
    pol = Policy(model, cfg, _norm(2), "bc", action_low=[-0.1, -0.2], action_high=[0.1, 0.2])
    pol.reset(2)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (2, 64, 64, 3), dtype=np.uint8) for _ in range(4)]
    for px in frames:
        for _ in range(cfg.frameskip):
            pol.act(px)
    lengths = [(z.shape[1], a.shape[1]) for z, a in ContextSpy.seen]
    assert lengths == [(1, 0), (2, 1), (3, 2), (3, 2)]  # 3 clean latents + the target = T = 4
    z, a = ContextSpy.seen[-1]
    encoded = [pol.encode(px) for px in frames[1:]]
    torch.testing.assert_close(z, torch.stack(encoded, 1))
    executed = torch.tensor([0.1, 0.2]).repeat(cfg.frameskip)  # what the env got: clipped
    torch.testing.assert_close(a, executed.expand_as(a))


def test_bridge_off_puts_gaussian_sources_in_every_tau_z_zero_state_slot():
    spy, ctx = Spy(), _ctx()
    src = torch.randn(2, 3)
    bc_actions(spy, ctx, 2, torch.zeros(2, 4), bridge=False, source=src)
    assert all(torch.equal(c["z_in"], src) for c in spy.calls)
    spy.calls.clear()
    video_inverse_actions(spy, ctx, 2, torch.zeros(2, 4), torch.zeros(2, 4), False, src)
    torch.testing.assert_close(spy.calls[0]["z_in"], src)
    with pytest.raises(ValueError, match="Gaussian source"):
        bc_actions(spy, ctx, 2, torch.zeros(2, 4), bridge=False)


def test_bridge_off_forward_rollout_reprojects_on_the_straight_chord():
    from qantara.infer.rollout import forward_step

    spy, ctx = Spy(z_shift=1.0), _ctx()
    src = torch.randn(2, 3)
    z_hat = forward_step(spy, ctx, torch.zeros(2, 4), 4, 1.0, None, bridge=False, source=src)
    z_ins = [c["z_in"] for c in spy.calls]
    torch.testing.assert_close(z_ins[0], src)
    x_hat = ctx.z[:, -1] + 1.0  # the spy's prediction at every step
    for k, z_in in enumerate(z_ins[1:], start=1):
        t = k / 4
        torch.testing.assert_close(z_in, t * x_hat + (1 - t) * src)
    torch.testing.assert_close(z_hat, x_hat)


def test_bridge_off_checkpoints_plan_from_noise_sources():
    """A bridge-off model's paradigms pass noise, not z_t, into the tau_z = 0 slot."""
    torch.manual_seed(0)
    cfg = tiny_config()
    cfg.objective.bridge, cfg.predictor.residual_head = False, False
    model = randomise_zero_init(WorldModel(cfg.validate())).eval()
    E, D, A = 2, cfg.predictor.latent_dim, cfg.predictor.action_dim
    z, goal = torch.randn(E, 1, D), torch.randn(E, D)
    for name in ("cem", "bc", "video_inverse"):
        spy = Spy(A=A, D=D)
        spy.forward = lambda a, zs, ta, tz, z_prev=None, spy=spy, **kw: (
            spy.calls.append({"z_in": zs[:, -1].clone(), "tau_z": tz[:, -1].clone()})
            or (torch.zeros(a.shape), zs.clone())
        )
        p = PARADIGMS[name](model, cfg.plan, cached=False, predictor=spy)
        with torch.no_grad():
            p.tokens(z, z.new_zeros(E, 0, A), goal, torch.Generator().manual_seed(1))
        sources = [c["z_in"] for c in spy.calls if (c["tau_z"] == 0).all()]
        assert sources, name
        for s in sources:
            assert not torch.allclose(s[:E], z[:, -1]), name  # not z_t: Gaussian noise


def test_latency_is_per_step_at_batch_one_after_a_warm_up(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(protocol.time, "perf_counter", clock)

    class Planner:  # one call per 25 steps, the first one slow (compilation, caches)
        def __init__(self):
            self.calls, self.left = 0, 0

        def reset(self, n, seed=0):
            assert n == 1
            self.left = 0

        def act(self, px, goal, active=None):
            assert px.shape[0] == 1
            if self.left == 0:
                clock.t += 5.0 if self.calls == 0 else 0.100 + 0.001 * self.calls
                self.calls += 1
                self.left = 25
            self.left -= 1
            return np.zeros((1, 2), np.float32)

    n = 6
    data = {
        "start_state": np.full((n, 2), 20.0),
        "goal_state": np.full((n, 2), 50.0),
        "goal_pixels": np.zeros((n, 64, 64, 3), np.uint8),
        "image_size": 64,
    }
    r = protocol.measure_latency("tworoom", Planner(), data, episodes=5, warmup=1)
    per_step = [(100 + k) / 25 for k in range(1, 6)]
    np.testing.assert_allclose(r["latency_ms_per_step_episodes"], per_step)
    assert r["latency_ms_per_step"] == pytest.approx(np.median(per_step))


@pytest.mark.parametrize(
    "folder", sorted(p.name for p in (Path(__file__).parents[1] / "checkpoints").iterdir())
)
def test_shipped_checkpoints_load_and_act_with_every_paradigm(folder):
    from qantara import checkpoint, envs
    from qantara.model.world_model import MODEL_PARADIGMS

    path = Path(__file__).parents[1] / "checkpoints" / folder
    model, cfg, norm, doc = checkpoint.load(path)
    env = envs.make(doc["meta"]["dataset_attrs"]["env"], image_size=cfg.encoder.image_size)
    obs, _ = env.reset(seed=0)
    px = obs["pixels"][None]
    for name in MODEL_PARADIGMS[cfg.model]:  # every paradigm that checkpoint serves
        cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 16, 4, 1
        pol = Policy(model, cfg, norm, name, env.action_space.low, env.action_space.high)
        pol.reset(1)
        a = pol.act(px, px)
        assert a.shape == (1, env.action_space.shape[0]) and np.isfinite(a).all()
        assert (a >= env.action_space.low).all() and (a <= env.action_space.high).all()


@pytest.mark.parametrize("paradigm", ["cem", "bc"])
def test_frames_the_policy_does_not_read_are_not_drawn_and_nothing_changes(paradigm):
    """Lazy rendering (envs with `render_pixels`): the same frames reach the policy when
    it reads one, the same outcomes, and the skipped steps really draw nothing."""
    from qantara.envs.reacher import ReacherEnv

    model, cfg = _random_model(6)
    cfg.plan.horizon = 2  # a CEM plan covers 10 env steps, a BC chunk 5
    n, budget = 2, 12
    env = ReacherEnv(image_size=64)
    starts = []
    for i in range(n):
        env.reset(seed=i)
        starts.append(env.get_state())
    data = {
        "start_state": np.stack(starts),
        "goal_state": np.stack(starts[::-1]),
        "goal_pixels": np.zeros((n, 64, 64, 3), np.uint8),
        "image_size": 64,
    }

    class Seen(Policy):
        def act(self, px, goal=None, active=None):
            if self.reads_next_obs:
                self.read.append(px.copy())
            return super().act(px, goal, active=active)

    class Eager:  # the same policy without `reads_next_obs`: every frame is drawn
        def __init__(self, inner):
            self.inner = inner

        def reset(self, *a, **k):
            self.inner.reset(*a, **k)

        def act(self, *a, **k):
            return Seen.act(self.inner, *a, **k)

    draws = {"n": 0}
    real = ReacherEnv.render

    def counting(self):
        draws["n"] += 1
        return real(self)

    runs = {}
    for name in ("lazy", "eager"):
        pol = Seen(model, cfg, _norm(2), paradigm)
        pol.read = []
        wrapper = pol if name == "lazy" else Eager(pol)
        draws["n"] = 0
        ReacherEnv.render = counting
        try:
            r = run_episodes("reacher", wrapper, data, seed=0, budget=budget, progress=False)
        finally:
            ReacherEnv.render = real
        runs[name] = (r, pol.read, draws["n"])
    (lazy, lazy_read, lazy_draws), (eager, eager_read, eager_draws) = runs["lazy"], runs["eager"]
    assert len(lazy_read) == len(eager_read) == budget // (10 if paradigm == "cem" else 5) + 1
    for a, b in zip(lazy_read, eager_read):
        np.testing.assert_array_equal(a, b)
    assert lazy["success"].tolist() == eager["success"].tolist()
    assert lazy_draws < eager_draws


def test_compiled_policy_plans_as_the_eager_one_and_keeps_its_code_on_disk(monkeypatch, tmp_path):
    """plan.compile: the same plans as eager (every paradigm that runs blocks), the
    model's own predictor left eager, the generated code in TORCHINDUCTOR_CACHE_DIR."""
    from qantara.config import apply_plan
    from qantara.errors import ConfigError
    from qantara.infer.compiled import cache_dir

    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "inductor"))
    model, cfg = _random_model(6)
    px = torch.randint(0, 255, (2, 64, 64, 3), dtype=torch.uint8).numpy()
    for name in ("cem", "bc"):
        plans = []
        for flag in (False, True):
            c = apply_plan(copy.deepcopy(cfg), {"compile": flag})
            pol = Policy(model, c, _norm(2), name)
            assert (pol.paradigm.predictor is model.predictor) == (not flag)
            pol.reset(2, seed=4)
            pol.act(px, px)
            plans.append(pol.executed)
        torch.testing.assert_close(plans[1], plans[0], atol=1e-5, rtol=0)
    assert cache_dir() == tmp_path / "inductor"
    assert any(p.is_file() for p in cache_dir().rglob("*"))
    assert all("forward" not in vars(b) for b in model.predictor.blocks)  # left eager
    with pytest.raises(ConfigError, match="plan.compile"):
        apply_plan(cfg, {"compile": "yes"})


def test_a_machine_that_cannot_compile_gets_an_error_naming_plan_compile():
    from qantara.errors import ConfigError
    from qantara.infer.compiled import compiled

    def broken_backend(graph, inputs):
        raise RuntimeError("no C++ compiler found")

    model, cfg = _random_model(7)
    pred = compiled(model.predictor, backend=broken_backend)
    R, D, A = 3, cfg.predictor.latent_dim, cfg.predictor.action_dim
    z, a = torch.randn(R, 2, D), torch.randn(R, 2, A)
    with torch.no_grad(), pytest.raises(ConfigError, match="plan.compile.*no C\\+\\+ compiler"):
        pred.full(a, z, torch.ones(1, 2), torch.ones(1, 2), z_prev=z)


def test_bridge_off_cem_shares_one_source_draw_across_an_episodes_candidates():
    """Common random numbers, as the release: every candidate of an episode (and every
    iteration) rolls out from the same Gaussian state source; episodes differ."""
    torch.manual_seed(0)
    cfg = tiny_config()
    cfg.objective.bridge, cfg.predictor.residual_head = False, False
    cfg.plan.candidates, cfg.plan.elites, cfg.plan.iterations = 8, 2, 2
    model = randomise_zero_init(WorldModel(cfg.validate())).eval()
    E, D, A = 2, cfg.predictor.latent_dim, cfg.predictor.action_dim
    N, H = cfg.plan.candidates, cfg.plan.horizon
    seen = []
    p = PARADIGMS["cem"](model, cfg.plan, cached=False)
    real = p.terminal

    def recording(z, a, actions, cache, xi, source):
        seen.append(source.clone())  # (H, E * N, D), episode-major rows
        return real(z, a, actions, cache, xi, source)

    p.terminal = recording
    z, goal = torch.randn(E, 1, D), torch.randn(E, D)
    with torch.no_grad():
        p.tokens(z, z.new_zeros(E, 0, A), goal, torch.Generator().manual_seed(1))
    assert len(seen) == cfg.plan.iterations
    for src in seen:
        per_episode = src.view(H, E, N, D)
        assert torch.equal(per_episode, per_episode[:, :, :1].expand_as(per_episode))
        assert not torch.allclose(per_episode[:, 0, 0], per_episode[:, 1, 0])
        torch.testing.assert_close(src, seen[0])  # the same draw in every iteration


def _goal_aware(name, model, cfg, **plan):
    from qantara.infer.policy import PARADIGMS

    cfg.plan = dataclasses.replace(cfg.plan, horizon=3, candidates=16, elites=4, **plan)
    return PARADIGMS[name](model, cfg.plan.resolved(None), cached=True)


@pytest.mark.parametrize("name", ["bc_rank", "bc_cem"])
def test_goal_aware_bc_plans_a_chunk_per_episode_and_the_goal_changes_it(name):
    model, cfg = _random_model(4)
    par = _goal_aware(name, model, cfg, proposals=8, refine_iterations=2, iterations=2)
    E, A, D = 3, cfg.predictor.action_dim, cfg.predictor.latent_dim
    g = torch.Generator().manual_seed(0)
    z, a = torch.randn(E, 3, D, generator=g), torch.randn(E, 2, A, generator=g)
    goals = torch.randn(2, E, D, generator=g) * 3
    with torch.no_grad():
        out = [par.tokens(z, a, goal, torch.Generator().manual_seed(5)) for goal in goals]
        again = par.tokens(z, a, goals[0], torch.Generator().manual_seed(5))
    assert out[0].shape == (E, 3, A) and torch.isfinite(out[0]).all()
    assert par.context_frames == 3 and par.needs_goal
    torch.testing.assert_close(out[0], again)  # the same draws, the same plan
    assert not torch.allclose(out[0], out[1])  # another goal, another choice


def test_bc_rank_executes_the_proposal_ending_nearest_the_goal():
    model, cfg = _random_model(4)
    par = _goal_aware("bc_rank", model, cfg, proposals=6)
    E, A, D = 2, cfg.predictor.action_dim, cfg.predictor.latent_dim
    z, a = torch.randn(E, 3, D), torch.randn(E, 2, A)
    with torch.no_grad():
        chunks, ends = par.proposals(z, a, torch.Generator().manual_seed(1), torch.arange(E))
        goal = ends[:, 4] + 1e-3  # proposal 4 ends (nearly) at the goal
        chosen = par.tokens(z, a, goal, torch.Generator().manual_seed(1))
    assert chunks.shape == (E, 6, 3, A) and ends.shape == (E, 6, D)
    torch.testing.assert_close(chosen, chunks[:, 4])


def test_bc_cem_with_no_iterations_returns_the_bc_proposals_mean():
    model, cfg = _random_model(4)
    par = _goal_aware("bc_cem", model, cfg, proposals=5, refine_iterations=0)
    E, A, D = 2, cfg.predictor.action_dim, cfg.predictor.latent_dim
    z, a, goal = torch.randn(E, 3, D), torch.randn(E, 2, A), torch.randn(E, D)
    with torch.no_grad():
        chunks, _ = par.proposals(z, a, torch.Generator().manual_seed(2), torch.arange(E))
        plan = par.tokens(z, a, goal, torch.Generator().manual_seed(2))
    torch.testing.assert_close(plan, chunks.mean(1))
    torch.testing.assert_close(plan[:, 0], chunks[:, :, 0].mean(1))  # the first action
    # the proposals are BC's own samples: their first token is BC's on the same window
    from qantara.infer.rollout import Context, bc_actions

    noise = torch.randn(E, 5, 3, A, generator=torch.Generator().manual_seed(2))
    first = bc_actions(model.predictor, Context(z, a), cfg.plan.action_steps, noise[:, 0, 0])
    torch.testing.assert_close(chunks[:, 0, 0], first, atol=1e-5, rtol=1e-4)


def test_goal_aware_bc_is_served_by_qantara_checkpoints_only():
    from qantara.infer.policy import paradigm_class

    assert paradigm_class("qantara", "bc_rank").name == "bc_rank"
    with pytest.raises(ConfigError, match="serves"):
        paradigm_class("lewm", "bc_cem")


def test_goal_aware_benchmark_compares_every_variant_and_resumes(tiny_run, tworoom_file, tmp_path):
    """benchmarks/experiments/goal_aware.py at toy size: every variant evaluated and timed,
    the summary's target verdict, the plot; run again, nothing is evaluated twice."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from qantara.eval.evaluate import evaluate, save_result

    root = Path(__file__).parents[1]
    out, png = tmp_path / "goal-aware.json", tmp_path / "goal-aware.png"
    suite = tmp_path / "tworoom-s1.json"  # the suite cell's evaluation of BC, reused
    bc = evaluate(tiny_run, tworoom_file, ["bc"], episodes=1, progress=False, latency_episodes=1)
    save_result(suite, bc)
    cmd = [sys.executable, str(root / "benchmarks/experiments/goal_aware.py"), "--envs", "tworoom"]
    cmd += ["--seeds", "1", "--checkpoint", str(tiny_run), "--data", str(tworoom_file)]
    cmd += ["--episodes", "1", "--eval-seeds", "1", "--latency-episodes", "1"]
    cmd += ["--out", str(out), "--plot", str(png), "--reuse", str(tmp_path / "{env}-s{seed}.json")]
    first = subprocess.run(cmd, check=True, capture_output=True, text=True)
    assert "bc_rank seed 0" in first.stderr  # the evaluations' progress bars
    assert "bc seed 0" not in first.stderr and "(default): evaluating" in first.stderr
    doc = json.loads(out.read_text())
    assert doc["cells"]["tworoom"]["bc"]["1"]["from"] == str(suite)
    rows = doc["summary"]["tworoom"]["variants"]
    assert rows["bc"]["success_rate"] == bc["paradigms"]["bc"]["success_rate"]
    assert {r["paradigm"] for r in rows.values()} == {"cem", "bc", "bc_rank", "bc_cem"}
    assert len(rows) == 11 and all(r["latency_ms_per_step"] > 0 for r in rows.values())
    assert doc["cells"]["tworoom"]["bc_rank n16"]["1"]["plan"] == {"proposals": 16}
    target = doc["summary"]["tworoom"]["target"]
    assert set(target["reaching_cem_within_its_std"]) <= set(target["at_a_fifth_of_cem_latency"])
    assert png.stat().st_size > 0 and doc["provenance"]["cpu"]
    assert doc["cells"]["tworoom"]["bc_rank n16"]["1"]["cpu"] == doc["provenance"]["cpu"]
    again = subprocess.run(cmd, check=True, capture_output=True, text=True)
    assert "seed 0" not in again.stderr  # no evaluation's progress bar: all were skipped
    # the first run's command and provenance stay named beside the cells it made
    (earlier,) = json.loads(out.read_text())["earlier_runs"]
    assert earlier == {"command": doc["command"], "provenance": doc["provenance"]}


def test_goal_aware_cem_rows_name_each_iteration_count_once():
    """The default's iteration count is its own row, never a second evaluation of it."""
    from .conftest import load_script

    goal_aware = load_script("benchmarks/experiments/goal_aware.py")

    def cem(rows):
        return [(label, plan) for label, paradigm, plan in rows if paradigm == "cem"]

    assert cem(goal_aware.variants(10)) == [
        ("cem i1", {"iterations": 1}),
        ("cem i3", {"iterations": 3}),
        ("cem i10 (default)", {}),
    ]
    assert [label for label, _ in cem(goal_aware.variants(30))] == [
        "cem i1",
        "cem i3",
        "cem i10",
        "cem i30 (default)",
    ]
    labels = [label for label, _, _ in goal_aware.variants(30)]
    assert len(labels) == len(set(labels)) == 11

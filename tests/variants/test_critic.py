"""The critic (issue 15 variant 4): V = R^V s̄ learned by TD(λ_V), credit δ = r + V' - V."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from synthetic import not_end, run, same

from biodream.core.config import ConfigError, resolve
from biodream.core.neurons import readout
from biodream.core.plasticity import PolicyEvidence, PolicyTrace, policy_trace_step, td_errors


def test_td_errors_bootstrap_within_segments():
    r = torch.tensor([[1.0], [0.0], [2.0], [0.0], [-1.0]])
    v = torch.tensor([[0.5], [1.0], [0.0], [3.0], [2.0]])
    seg_end = torch.tensor([False, True, False, False, True])
    d = td_errors(r, v, seg_end)
    # δ_t = r_t + V_{t+1} - V_t, and δ = r at the last step of each segment
    np.testing.assert_allclose(d[:, 0].numpy(), [1.5, 0.0, 5.0, -1.0, -1.0])
    assert torch.equal(td_errors(r, v)[-1], r[-1])


def _steps(T=7, B=2, N=5, K=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    rnd = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    return [(rnd(B, K), rnd(B, N), rnd(B, N), rnd(B, N), rnd(B)) for _ in range(T)]


def test_the_critic_credits_td_errors_in_the_policy_aggregate():
    """G with a critic equals the online traces run on δ_t instead of r_t."""
    B, N, K, lam = 2, 5, 3, 0.9
    steps = _steps(B=B, N=N, K=K)
    R_V = torch.randn(B, 1, N, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    value = lambda s_bar: readout(R_V, s_bar).reshape(B)  # noqa: E731  V = R^V s̄
    ev = PolicyEvidence(B, N, K, 10, lam, True, "cpu", torch.float64, value=value)
    for delta, post, e, s_bar, r in steps:
        ev.add(delta, post, e, s_bar, r)
    r = torch.stack([s[4] for s in steps])
    v = torch.stack([(R_V[:, 0] * s[3]).sum(-1) for s in steps])
    d = td_errors(r, v)
    z, zo = torch.zeros(B, N, N, dtype=torch.float64), torch.zeros(B, K, N, dtype=torch.float64)
    tr = PolicyTrace(z, zo, z.clone(), zo.clone())
    for t, (delta, post, e, s_bar, _) in enumerate(steps):
        tr = policy_trace_step(tr, delta, post, e, s_bar, d[t], lam)
    G_rec, G_out = ev.total()
    torch.testing.assert_close(G_rec, tr.G_rec, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(G_out, tr.G_out, rtol=1e-12, atol=1e-12)
    # TD(λ_V) forward view: Σ_t δ_t z_t, z_t = Σ_{t' ≤ t} λ_V^{t-t'} s̄_{t'}
    lam_V, zt = 0.7, torch.zeros(B, N, dtype=torch.float64)
    want = torch.zeros(B, N, dtype=torch.float64)
    for t, (*_, s_bar, _) in enumerate(steps):
        zt = lam_V * zt + s_bar
        want += d[t].unsqueeze(-1) * zt
    torch.testing.assert_close(ev.value_gradient(lam_V)[:, 0], want, rtol=1e-12, atol=1e-12)


def test_the_critic_needs_the_reordered_form():
    with pytest.raises(ConfigError):
        resolve("authors", ["agent.critic=true", "agent_fast=false"])
    assert not resolve("authors").agent.critic


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("critic")
    return run(tmp, "plain"), run(tmp, "critic", ["agent.critic=true"], games=3, record=(0, 1))


def test_game_0_is_untouched_and_v_learns_from_it(pair):
    """V starts at 0, so game 0 (and its actor update) is the plain learner's; R^V then
    moves, and game 1's actor update differs."""
    (d_s, s), (d_c, c) = pair
    same(s["game_0"], c["game_0"], s["game_0"])  # incl. W.end, R_pi.end: δ = r while V = 0
    same(s["dream_0"], c["dream_0"], not_end(s["dream_0"]))  # the same dream dynamics
    assert not np.array_equal(s["dream_0"]["agent.W.end"], c["dream_0"]["agent.W.end"])
    same(s["game_1"], c["game_1"], ["model.W"])  # the dream's critic credit moves the agent only
    assert not np.array_equal(s["game_1"]["agent.W"], c["game_1"]["agent.W"])
    t = load_file(str(d_c / "checkpoint" / "state.safetensors"))
    R_V = t["agent.critic.R_V"]
    assert R_V.shape == (2, 1, 40) and float(R_V.abs().max()) > 0
    assert "agent.critic.R_V.adam.exp_avg" in t
    assert "agent.critic.R_V" not in load_file(str(d_s / "checkpoint" / "state.safetensors"))


def test_the_critic_resumes_from_a_checkpoint(pair, tmp_path):
    from biodream.run.directory import RunDir, read_config
    from biodream.run.training import build_run, load_checkpoint

    _, (d_c, _) = pair
    cfg = read_config(d_c)
    system, hooks = build_run(cfg)
    assert load_checkpoint(RunDir(d_c, cfg), system, hooks) == 3
    t = load_file(str(d_c / "checkpoint" / "state.safetensors"))
    critic = hooks["critic"]
    torch.testing.assert_close(critic.R_V, t["agent.critic.R_V"], rtol=0, atol=0)
    st = critic.opt.state_tensors()
    torch.testing.assert_close(
        st["R_V.adam.exp_avg"], t["agent.critic.R_V.adam.exp_avg"], rtol=0, atol=0
    )

"""The local learning rules of ``biodream.core.plasticity`` against independent references.

(a) The world-model rule (SPEC §4) is minus the gradient of its loss, by autodiff, with the
    spike history and the traces held constant (e-prop's "numerical verification", as
    pytest asserts): the readout depends on W only through the surrogate
    ∂s̄_i/∂w_ij = p_i e_j.
(b) The one-product episode aggregate equals the online F/G form (SPEC §5-6), and the
    discounted future reward equals its double sum.
(c) Each comparison can fail: one perturbed element breaks it.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from biodream.core.plasticity import (
    PolicyEvidence,
    PolicyTrace,
    discounted_future,
    model_gradients,
    model_targets,
    policy_aggregate,
    policy_factors,
    policy_trace_step,
)

B, N, D = 3, 7, 4
C_REC_R = 0.5
RTOL, ATOL = 1e-12, 1e-12


def world_model_case(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random float64 inputs of the world-model rule: p, e, s̄, R^ξ, R^r, W, Δξ*, r*."""
    g = torch.Generator().manual_seed(seed)

    def rnd(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g, dtype=torch.float64)

    W = rnd(B, N, N)
    W[:, range(N), range(N)] = 0.0
    return {
        "p": torch.rand(B, N, generator=g, dtype=torch.float64) * 0.25,
        "e": torch.rand(B, N, generator=g, dtype=torch.float64),
        "s_bar": torch.rand(B, N, generator=g, dtype=torch.float64),
        "R_xi": rnd(B, D, N),
        "R_r": rnd(B, 1, N),
        "W": W,
        "dxi_star": 3.0 * rnd(B, D),
        "r_star": rnd(B),
    }


def autodiff_model_gradients(c: dict[str, torch.Tensor], c_rec_r: float):
    """-∂E/∂(W, R^ξ, R^r) by torch.autograd, with spikes and traces held constant.

    E_W = ½‖Δξ* - R^ξ s̄_sur‖² + c_rec_r ½ (r* - R^r s̄_sur)²,
    s̄_sur = sg(s̄) + p ⊙ (W e - sg(W e))  (value s̄, derivative ∂s̄_i/∂w_ij = p_i e_j);
    E_R = ½‖Δξ* - R^ξ s̄‖² + ½ (r* - R^r s̄)².
    """
    W = c["W"].clone().requires_grad_(True)
    R_xi = c["R_xi"].clone().requires_grad_(True)
    R_r = c["R_r"].clone().requires_grad_(True)
    p, e, s_bar = c["p"], c["e"], c["s_bar"]

    We = torch.bmm(W, e.unsqueeze(-1)).squeeze(-1)
    s_sur = s_bar.detach() + p * (We - We.detach())
    xi_hat = torch.bmm(R_xi.detach(), s_sur.unsqueeze(-1)).squeeze(-1)
    r_hat = torch.bmm(R_r.detach(), s_sur.unsqueeze(-1)).squeeze(-1).squeeze(-1)
    E_W = (
        0.5 * ((c["dxi_star"] - xi_hat) ** 2).sum()
        + c_rec_r * 0.5 * ((c["r_star"] - r_hat) ** 2).sum()
    )
    (dW,) = torch.autograd.grad(E_W, W)

    xi_hat = torch.bmm(R_xi, s_bar.unsqueeze(-1)).squeeze(-1)
    r_hat = torch.bmm(R_r, s_bar.unsqueeze(-1)).squeeze(-1).squeeze(-1)
    E_R = 0.5 * ((c["dxi_star"] - xi_hat) ** 2).sum() + 0.5 * ((c["r_star"] - r_hat) ** 2).sum()
    dR_xi, dR_r = torch.autograd.grad(E_R, (R_xi, R_r))
    return -dW, -dR_xi, -dR_r


def library_model_gradients(c: dict[str, torch.Tensor], c_rec_r: float):
    """The library's rule, fed the errors ε_ξ = Δξ* - R^ξ s̄ and ε_r = r* - R^r s̄."""
    s = c["s_bar"].unsqueeze(-1)
    eps_xi = c["dxi_star"] - torch.bmm(c["R_xi"], s).squeeze(-1)
    eps_r = c["r_star"] - torch.bmm(c["R_r"], s).squeeze(-1).squeeze(-1)
    return model_gradients(eps_xi, eps_r, c["p"], c["e"], c["s_bar"], c["R_xi"], c["R_r"], c_rec_r)


@pytest.mark.parametrize("c_rec_r", [C_REC_R, 0.1, 0.0])
def test_model_rule_is_autodiff_of_its_loss(c_rec_r: float) -> None:
    c = world_model_case()
    want = autodiff_model_gradients(c, c_rec_r)
    got = library_model_gradients(c, c_rec_r)
    for name, g, w in zip(("G_rec", "G_xi", "G_r"), got, want, strict=True):
        assert g.shape == w.shape, f"{name}: {tuple(g.shape)} vs {tuple(w.shape)}"
        assert w.abs().max() > 1e-3, f"{name}: a vanishing reference proves nothing"
        torch.testing.assert_close(g, w, rtol=RTOL, atol=ATOL, msg=f"{name} != -dE/d{name}")


def test_model_rule_comparison_can_fail() -> None:
    c = world_model_case(seed=1)
    want = autodiff_model_gradients(c, C_REC_R)
    G_rec, G_xi, G_r = library_model_gradients(c, C_REC_R)
    G_rec = G_rec.clone()
    G_rec[1, 2, 3] += 1e-6
    with pytest.raises(AssertionError):
        torch.testing.assert_close(G_rec, want[0], rtol=RTOL, atol=ATOL)
    # a wrong coefficient in the loss is caught too
    other = autodiff_model_gradients(c, 2 * C_REC_R)
    with pytest.raises(AssertionError):
        torch.testing.assert_close(library_model_gradients(c, C_REC_R)[0], other[0])


def test_model_targets_clip() -> None:
    xi = torch.tensor([[10.0, 0.0, 5.0, 100.0]], dtype=torch.float64)
    xi_next = torch.tensor([[12.0, 31.0, -26.0, 70.0]], dtype=torch.float64)
    got = model_targets(xi, xi_next, 30.0)
    torch.testing.assert_close(got, torch.tensor([[2.0, 0.0, 0.0, -30.0]], dtype=torch.float64))
    torch.testing.assert_close(model_targets(xi, xi_next, None), xi_next - xi)


# --------------------------------------------------------------------------- policy gradient

T_EP, K, N_A = 40, 3, 9
LAM = 0.998


def policy_episode(seed: int = 0) -> dict[str, torch.Tensor]:
    """A random episode: actions, π, p, e, s̄, rewards (T, B, ...) and R^π (B, K, N)."""
    g = torch.Generator().manual_seed(seed)
    f64 = torch.float64
    logits = torch.randn(T_EP, B, K, generator=g, dtype=f64)
    r = torch.randn(T_EP, B, generator=g, dtype=f64)
    r[torch.rand(T_EP, B, generator=g) < 0.5] = 0.0  # sparse rewards, as in Pong
    return {
        "action": torch.randint(0, K, (T_EP, B), generator=g),
        "pi": torch.softmax(logits, -1),
        "p": torch.rand(T_EP, B, N_A, generator=g, dtype=f64) * 0.25,
        "e": torch.rand(T_EP, B, N_A, generator=g, dtype=f64),
        "s_bar": (torch.rand(T_EP, B, N_A, generator=g, dtype=f64) < 0.3).to(f64),
        "r": r,
        "R_pi": 0.1 * torch.randn(B, K, N_A, generator=g, dtype=f64),
    }


def online_aggregate(ep: dict[str, torch.Tensor], lam: float) -> tuple[PolicyTrace, list, list]:
    """The online form, step by step (SPEC §5); also returns each step's δ and post."""
    rec, out = (
        torch.zeros(B, N_A, N_A, dtype=torch.float64),
        torch.zeros(B, K, N_A, dtype=torch.float64),
    )
    tr = PolicyTrace(F_rec=rec, F_out=out, G_rec=rec.clone(), G_out=out.clone())
    deltas, posts = [], []
    for t in range(T_EP):
        delta, post = policy_factors(ep["action"][t], ep["pi"][t], ep["p"][t], ep["R_pi"])
        tr = policy_trace_step(tr, delta, post, ep["e"][t], ep["s_bar"][t], ep["r"][t], lam)
        deltas.append(delta)
        posts.append(post)
    return tr, deltas, posts


def test_policy_factors_direct() -> None:
    ep = policy_episode()
    t = 7
    delta, post = policy_factors(ep["action"][t], ep["pi"][t], ep["p"][t], ep["R_pi"])
    for b in range(B):
        a = int(ep["action"][t, b])
        d = -ep["pi"][t, b].numpy().copy()
        d[a] += 1.0
        np.testing.assert_allclose(delta[b].numpy(), d, rtol=1e-14, atol=1e-15)
        want = (ep["R_pi"][b].numpy().T @ d) * ep["p"][t, b].numpy()
        np.testing.assert_allclose(post[b].numpy(), want, rtol=1e-13, atol=1e-15)


def direct_online(ep, deltas, posts, lam):
    """The online form in plain numpy, one realization at a time (independent of torch)."""
    G_rec = np.zeros((B, N_A, N_A))
    G_out = np.zeros((B, K, N_A))
    for b in range(B):
        F_rec = np.zeros((N_A, N_A))
        F_out = np.zeros((K, N_A))
        for t in range(T_EP):
            F_rec = lam * F_rec + np.outer(posts[t][b].numpy(), ep["e"][t, b].numpy())
            F_out = lam * F_out + np.outer(deltas[t][b].numpy(), ep["s_bar"][t, b].numpy())
            G_rec[b] += float(ep["r"][t, b]) * F_rec
            G_out[b] += float(ep["r"][t, b]) * F_out
    return G_rec, G_out


@pytest.mark.parametrize("lam", [LAM, 0.9, 1.0])
def test_policy_aggregate_equals_online_form(lam: float) -> None:
    ep = policy_episode()
    tr, deltas, posts = online_aggregate(ep, lam)
    post, delta = torch.stack(posts), torch.stack(deltas)
    G_rec = policy_aggregate(post, ep["e"], ep["r"], lam)
    G_out = policy_aggregate(delta, ep["s_bar"], ep["r"], lam)
    assert tr.G_rec.abs().max() > 1e-3 and tr.G_out.abs().max() > 1e-3
    torch.testing.assert_close(G_rec, tr.G_rec, rtol=1e-11, atol=1e-12)
    torch.testing.assert_close(G_out, tr.G_out, rtol=1e-11, atol=1e-12)
    # and the torch online form equals a plain numpy one
    G_rec_np, G_out_np = direct_online(ep, deltas, posts, lam)
    np.testing.assert_allclose(tr.G_rec.numpy(), G_rec_np, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(tr.G_out.numpy(), G_out_np, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("lam", [LAM, 0.5, 1.0, 0.0])
def test_discounted_future_double_sum(lam: float) -> None:
    r = policy_episode()["r"]
    got = discounted_future(r, lam)
    want = np.zeros((T_EP, B))
    rn = r.numpy()
    for t in range(T_EP):
        for tp in range(t, T_EP):
            want[t] += lam ** (tp - t) * rn[tp]
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-12, atol=1e-13)


def test_policy_aggregate_comparison_can_fail() -> None:
    ep = policy_episode()
    tr, deltas, posts = online_aggregate(ep, LAM)
    post, delta = torch.stack(posts), torch.stack(deltas)
    # one reward changed by 1e-4 in the aggregate's input only
    r = ep["r"].clone()
    r[17, 1] += 1e-4
    with pytest.raises(AssertionError):
        torch.testing.assert_close(
            policy_aggregate(post, ep["e"], r, LAM), tr.G_rec, rtol=1e-11, atol=1e-12
        )
    # one presynaptic trace changed
    s_bar = ep["s_bar"].clone()
    s_bar[3, 2, 4] += 1e-4
    with pytest.raises(AssertionError):
        torch.testing.assert_close(
            policy_aggregate(delta, s_bar, ep["r"], LAM), tr.G_out, rtol=1e-11, atol=1e-12
        )
    # a wrong trace decay
    with pytest.raises(AssertionError):
        torch.testing.assert_close(
            policy_aggregate(post, ep["e"], ep["r"], 0.99), tr.G_rec, rtol=1e-11, atol=1e-12
        )
    # the double sum would catch a wrong recursion
    c = discounted_future(ep["r"], LAM).clone()
    c[0, 0] += 1e-6
    with pytest.raises(AssertionError):
        torch.testing.assert_close(c, discounted_future(ep["r"], LAM), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("lam", [LAM, 0.9])
def test_evidence_carried_traces_equal_online_form(lam: float) -> None:
    """A dream inheriting the game's traces (SPEC §6a.2): the re-ordered evidence with
    ``carry_in(F_0)`` and its ``traces()`` equal the online F/G form started from F_0, over
    two traces (the second starts at F = 0)."""
    game, dream = policy_episode(), policy_episode(seed=1)
    forms = {}
    for fast in (True, False):
        evs = [PolicyEvidence(B, N_A, K, T_EP, lam, fast, "cpu", torch.float64) for _ in "gd"]
        for ev, ep in zip(evs, (game, dream), strict=True):
            if ev is evs[1]:
                ev.carry_in(*evs[0].traces())
            for t in range(T_EP):
                if ev is evs[1] and t == T_EP // 2:
                    ev.begin()
                delta, post = policy_factors(ep["action"][t], ep["pi"][t], ep["p"][t], ep["R_pi"])
                ev.add(delta, post, ep["e"][t], ep["s_bar"][t], ep["r"][t])
        forms[fast] = (*evs[0].traces(), *evs[1].total(), *evs[1].traces())
    assert forms[True][2].abs().max() > 1e-3
    for got, want in zip(forms[True], forms[False], strict=True):
        torch.testing.assert_close(got, want, rtol=1e-11, atol=1e-12)
    # not vacuous: without the carried traces the dream's G differs
    ev = PolicyEvidence(B, N_A, K, T_EP, lam, False, "cpu", torch.float64)
    for t in range(T_EP):
        if t == T_EP // 2:
            ev.begin()
        delta, post = policy_factors(
            dream["action"][t], dream["pi"][t], dream["p"][t], dream["R_pi"]
        )
        ev.add(delta, post, dream["e"][t], dream["s_bar"][t], dream["r"][t])
    with pytest.raises(AssertionError):
        torch.testing.assert_close(ev.total()[0], forms[False][2], rtol=1e-11, atol=1e-12)

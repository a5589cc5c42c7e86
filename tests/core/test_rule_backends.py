"""Every learning backend equals the written form of its rule (``biodream.core.plasticity``).

The world-model rule (SPEC §4) runs by torch.optim.Adam on plasticity's gradients
(``DenseModelAdam``) or by one compiled pass (``ModelAdam``; ``ReadoutAdam`` where W never
learns), beside a dense or a sparse recurrent input; the policy rule (SPEC §5) by the
online traces or the re-ordered one-product aggregate, then torch.optim.Adam. Each, over a
few steps in float64 (one with a realization sitting out, one with all of them, and steps
without learning where the sparse input's recursion runs), gives the
weights of the written form: plasticity's gradient (``model_gradients``, ``policy_factors``
and ``policy_trace_step``) and Adam ascent as Kingma and Ba write it (:class:`RefAdam`).
Adam's ε is large here, so that a gradient scaled by a wrong factor moves the weights
differently (with a small ε, Adam would nearly hide a constant factor); the ``can_fail``
tests perturb one factor of the reference by 1e-6 and see each comparison fail.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from biodream.core.config import AdamConfig, AgentConfig, ModelConfig
from biodream.core.networks import Agent, RecurrentInput, WorldModel
from biodream.core.optimizers import DenseModelAdam, ModelAdam, ReadoutAdam, compiled_model_adam
from biodream.core.plasticity import (
    PolicyEvidence,
    PolicyTrace,
    model_gradients,
    policy_factors,
    policy_trace_step,
)

B, N, D, K = 3, 12, 4, 3
T = 10
ADAM = AdamConfig(eps=0.5)
RTOL, ATOL = 1e-12, 1e-14
MASKS: list = [None, None, [True, False, True], [False] * B, "frozen", "frozen", None,
               [False, True, True], "frozen", "frozen"]  # fmt: skip
"""The world model's realizations that learn at each of the T steps (None: all; frozen: no
learning step, so that the sparse input's recursion runs under an unchanged W, twice: the
second time it must not reuse the Wᵀ of the first)."""
CPU = torch.device("cpu")
F64 = torch.float64


class RefAdam:
    """Adam ascent as written (Kingma & Ba 2015), per realization with its own step count::

    t ← t + 1;  m ← β1 m + (1 - β1) g;  v ← β2 v + (1 - β2) g²
    θ ← θ + lr · (m / (1 - β1ᵗ)) / (√(v / (1 - β2ᵗ)) + ε)
    """

    def __init__(self, theta: torch.Tensor, lr: float, adam: AdamConfig = ADAM):
        self.theta, self.lr, self.a = theta.clone(), lr, adam
        self.m, self.v = torch.zeros_like(theta), torch.zeros_like(theta)
        self.t = [0] * theta.shape[0]

    def step(self, g: torch.Tensor, mask: list[bool] | None = None) -> None:
        b1, b2, eps = self.a.beta1, self.a.beta2, self.a.eps
        for b in range(self.theta.shape[0]):
            if mask is not None and not mask[b]:
                continue
            self.t[b] += 1
            t = self.t[b]
            self.m[b] = b1 * self.m[b] + (1 - b1) * g[b]
            self.v[b] = b2 * self.v[b] + (1 - b2) * g[b] * g[b]
            m_hat, v_hat = self.m[b] / (1 - b1**t), self.v[b] / (1 - b2**t)
            self.theta[b] += self.lr * m_hat / (v_hat.sqrt() + eps)


def _model(kernel: str, rec_kernel: str, zero_diag: bool, no_rec: bool) -> WorldModel:
    c = ModelConfig(N=N, kernel=kernel, rec_kernel=rec_kernel, zero_diag=zero_diag, h=2.0,
                    lr_W=0.0 if no_rec else 0.01, w_std=0.0 if no_rec else None,
                    lr_R_xi=0.02, lr_R_r=0.005, c_rec_r=0.5)  # fmt: skip
    rngs = [np.random.default_rng(10 + b) for b in range(B)]
    m = WorldModel(c, ADAM, D, K, rngs, CPU, F64)
    g = torch.Generator().manual_seed(1)
    m.R_xi.copy_(torch.randn(B, D, N, generator=g, dtype=F64) * 0.3)  # post ≠ 0 from step 1
    m.R_r.copy_(torch.randn(B, 1, N, generator=g, dtype=F64) * 0.3)
    return m


def _check_recurrent_input(net) -> None:
    """The state's W ŝ is the product of today's W and ŝ, whichever way it was found."""
    want = torch.bmm(net.W, net.state.s_hat.unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(net.state.Ws_hat, want, rtol=RTOL, atol=ATOL)


def run_model(model: WorldModel, perturb: str | None = None) -> dict[str, float]:
    """T awake-like steps of ``model`` beside the written form; asserts they agree after
    each step. ``perturb``: the reference's factor made wrong by 1e-6 (``c_rec_r``, ``G_xi``,
    ``G_r``, ``diag``: G_rec's diagonal kept though zeroed)."""
    c, g = model.c, torch.Generator().manual_seed(2)
    ref = {k: RefAdam(getattr(model, k), lr) for k, lr in
           (("W", c.lr_W), ("R_xi", c.lr_R_xi), ("R_r", c.lr_R_r))}  # fmt: skip
    c_rec_r = c.c_rec_r * (1 + 1e-6) if perturb == "c_rec_r" else c.c_rec_r
    spikes = 0.0
    for t in range(T):
        action = torch.randint(0, K, (B,), generator=g)
        model.predict(action, torch.randn(B, D, generator=g, dtype=F64))
        _check_recurrent_input(model)
        spikes += float(model.state.s.sum())
        st, p = model.state, model.p()
        eps_xi = torch.randn(B, D, generator=g, dtype=F64)
        eps_r = torch.randn(B, generator=g, dtype=F64)
        G_rec, G_xi, G_r = model_gradients(
            eps_xi, eps_r, p, st.e, st.s_bar, ref["R_xi"].theta, ref["R_r"].theta, c_rec_r
        )
        if c.zero_diag and perturb != "diag":
            G_rec.diagonal(dim1=-2, dim2=-1).zero_()
        G_xi = G_xi * (1 + 1e-6) if perturb == "G_xi" else G_xi
        G_r = G_r * (1 + 1e-6) if perturb == "G_r" else G_r
        mask = MASKS[t]
        if mask == "frozen":
            continue
        model.learn(eps_xi, eps_r, None if mask is None else torch.tensor(mask))
        for k, G in (("W", G_rec), ("R_xi", G_xi), ("R_r", G_r)):
            if k != "W" or not model.no_rec:
                ref[k].step(G, mask)
            torch.testing.assert_close(getattr(model, k), ref[k].theta, rtol=RTOL, atol=ATOL)
    return {"spikes": spikes}


needs_compile = pytest.mark.skipif(
    compiled_model_adam() is None, reason="torch.compile does not work on this machine"
)
BACKENDS = [
    pytest.param("torch", "dense", True, id="torch-dense"),
    pytest.param("torch", "sparse", True, id="torch-sparse"),
    pytest.param("torch", "dense", False, id="torch-dense-diag"),
    pytest.param("compiled", "dense", True, id="compiled-dense", marks=needs_compile),
    pytest.param("compiled", "sparse", True, id="compiled-sparse", marks=needs_compile),
    pytest.param("compiled", "sparse", False, id="compiled-sparse-diag", marks=needs_compile),
]


@pytest.mark.parametrize("kernel, rec_kernel, zero_diag", BACKENDS)
def test_model_backend_equals_written_form(kernel: str, rec_kernel: str, zero_diag: bool):
    model = _model(kernel, rec_kernel, zero_diag, no_rec=False)
    want = {"torch": DenseModelAdam, "compiled": ModelAdam}[kernel]
    assert type(model.opt) is want
    assert model.rec_input is RecurrentInput[rec_kernel.upper()]
    assert run_model(model)["spikes"] > 0  # the sparse gather had work
    assert (model.W_T is not None) == (rec_kernel == "sparse")  # the recursion ran


@pytest.mark.parametrize(
    "kernel", ["torch", pytest.param("compiled", marks=needs_compile)]
)  # fmt: skip
def test_readout_backend_equals_written_form(kernel: str):
    """W = 0 and never learned: the readouts' backends, W untouched."""
    model = _model(kernel, "dense", True, no_rec=True)
    assert type(model.opt) is {"torch": DenseModelAdam, "compiled": ReadoutAdam}[kernel]
    assert model.rec_input is RecurrentInput.NONE
    run_model(model)
    assert (model.W == 0).all()


@pytest.mark.parametrize("perturb", ["c_rec_r", "G_xi", "G_r", "diag"])
@pytest.mark.parametrize("kernel, rec_kernel, zero_diag", BACKENDS[:2] + BACKENDS[3:5])
def test_model_comparison_can_fail(kernel, rec_kernel, zero_diag, perturb):
    """One factor of the written form off by 1e-6 (or G_rec's diagonal kept): the
    comparison fails for every backend."""
    with pytest.raises(AssertionError):
        run_model(_model(kernel, rec_kernel, zero_diag, no_rec=False), perturb)


# ----------------------------------------------------------------------------- the policy rule


def _agent(kernel: str) -> Agent:
    c = AgentConfig(N=N, kernel=kernel, h=2.0, lr_W=0.01, lr_R_pi=0.02, alpha_rout=0.05,
                    R_pi_std=0.5, lam=0.9)  # fmt: skip
    return Agent(c, ADAM, D, K, [np.random.default_rng(20 + b) for b in range(B)], CPU, F64)


def run_agent(agent: Agent, fast: bool, perturb: str | None = None) -> None:
    """Three episodes of T steps, an update after each (the second with a realization sitting
    out), beside the written form: the online traces of SPEC §5 and :class:`RefAdam`.
    ``perturb``: ``lam`` (the reference's λ off by 1e-6) or ``alpha`` (α_rout)."""
    c, g = agent.c, torch.Generator().manual_seed(3)
    lam = c.lam * (1 + 1e-6) if perturb == "lam" else c.lam
    alpha = c.alpha_rout * (1 + 1e-6) if perturb == "alpha" else c.alpha_rout
    ref = {"W": RefAdam(agent.W, c.lr_W), "R_pi": RefAdam(agent.R_pi, c.lr_R_pi)}
    ev = PolicyEvidence(B, N, K, T, c.lam, fast, CPU, F64)
    for mask in [None, [True, False, True], None]:
        agent.reset()
        ev.clear()
        z, zo = torch.zeros(B, N, N, dtype=F64), torch.zeros(B, K, N, dtype=F64)
        tr = PolicyTrace(z, zo, z.clone(), zo.clone())
        for _ in range(T):
            a, pi = agent.act(torch.randn(B, D, generator=g, dtype=F64), torch.rand(B, generator=g))
            _check_recurrent_input(agent)
            r = torch.randn(B, generator=g, dtype=F64)
            agent.accumulate(ev, a, pi, r)
            delta, post = policy_factors(a, pi, agent.p(), ref["R_pi"].theta)
            tr = policy_trace_step(tr, delta, post, agent.state.e, agent.state.s_bar, r, lam)
        agent.update(*ev.total(), mask=None if mask is None else torch.tensor(mask))
        G_rec = tr.G_rec.clone()
        G_rec.diagonal(dim1=-2, dim2=-1).zero_()
        ref["W"].step(G_rec, mask)
        ref["R_pi"].step(tr.G_out, mask)
        keep = torch.ones(B, dtype=F64) if mask is None else torch.tensor(mask, dtype=F64)
        ref["R_pi"].theta += alpha * tr.G_out * keep.view(-1, 1, 1)
        for k in ("W", "R_pi"):
            torch.testing.assert_close(getattr(agent, k), ref[k].theta, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("kernel", ["dense", "sparse"])
@pytest.mark.parametrize("fast", [False, True], ids=["online", "reordered"])
def test_policy_backend_equals_written_form(kernel: str, fast: bool):
    agent = _agent(kernel)
    assert agent.rec_input is RecurrentInput[kernel.upper()]
    run_agent(agent, fast)
    assert (agent.W_T is not None) == (kernel == "sparse")


@pytest.mark.parametrize("perturb", ["lam", "alpha"])
@pytest.mark.parametrize("fast", [False, True], ids=["online", "reordered"])
def test_policy_comparison_can_fail(fast: bool, perturb: str):
    with pytest.raises(AssertionError):
        run_agent(_agent("dense"), fast, perturb)


def test_a_write_of_W_is_seen_by_the_sparse_input():
    """Every optimizer step marks W written (``W._version``), even one every realization
    sat out, and so does an in-place torch write: the sparse input never reuses a Wᵀ or a
    W ŝ of an older W."""
    agent = _agent("sparse")
    v = agent.W._version
    agent.update_on_nothing(mask=torch.tensor([False] * B))
    assert agent.W._version != v
    model = _model("compiled" if compiled_model_adam() else "torch", "sparse", True, False)
    v = model.W._version
    model.learn(torch.zeros(B, D, dtype=F64), torch.zeros(B, dtype=F64))
    assert model.W._version != v
    g = torch.Generator().manual_seed(4)
    for _ in range(4):
        agent.step(torch.randn(B, D, generator=g, dtype=F64))
    agent.W.mul_(0.5)
    agent.step(torch.randn(B, D, generator=g, dtype=F64))
    _check_recurrent_input(agent)

"""The two local learning rules, as pure functions over batched tensors (SPEC §4, §5).

The one written form of both rules: their targets, errors and factors, and the
outer-product form that makes a gradient of them. The learning backends
(:mod:`biodream.core.optimizers`: torch.optim.Adam, the compiled passes) apply these factors and
derive none of their own; ``tests/core/test_rule_backends.py`` checks each against this form.

Shapes: B realizations, N neurons, D world variables, K actions. Every gradient here is an
*ascent* direction (Adam runs with ``maximize=True``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from biodream.core.neurons import bmm


def model_targets(
    xi: torch.Tensor, xi_next: torch.Tensor, delta_clip: float | None
) -> torch.Tensor:
    """The state target of SPEC §4: Δξ* = ξ_{t+1} - ξ_t with components |Δξ*| > delta_clip
    set to 0 (teleports). (B, D)."""
    d = xi_next - xi
    if delta_clip is not None:
        d = torch.where(d.abs() > delta_clip, torch.zeros_like(d), d)
    return d


def reward_trace(r_star: torch.Tensor, r: torch.Tensor, decay: float) -> torch.Tensor:
    """The reward target r*_t = decay · r*_{t-1} + r_t (SPEC §4: decay 0.5 in the authors'
    code, 0 for the paper's raw reward), (B,)."""
    return decay * r_star + r


def model_errors(
    target: torch.Tensor, dxi_hat: torch.Tensor, r_star: torch.Tensor, r_hat: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The errors of SPEC §4: ε_ξ = Δξ* - Δξ̂ (B, D) and ε_r = r* - r̂ (B,)."""
    return target - dxi_hat, r_star - r_hat


def outer(post: torch.Tensor, pre: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """The outer-product form of both rules (SPEC §4, §5), one per realization:
    outer(post, pre)[b, i, j] = post[b, i] · pre[b, j]; post (B, M), pre (B, N) → (B, M, N),
    written into ``out`` when given."""
    return torch.mul(post.unsqueeze(-1), pre.unsqueeze(-2), out=out)


class ModelFactors(NamedTuple):
    """The factors of the world model's rank-1 gradients (SPEC §4), one row per realization.

    post = (R^ξᵀ ε_ξ + c_rec_r R^rᵀ ε_r) ⊙ p (B, N), None where W does not learn; e and s̄
    (B, N); ε_ξ (B, D); ε_r (B,). Every backend (torch.optim.Adam, the compiled pass) takes
    its gradients from these by :func:`recurrent_gradient` and :func:`readout_gradients`."""

    post: torch.Tensor | None
    e: torch.Tensor
    s_bar: torch.Tensor
    eps_xi: torch.Tensor
    eps_r: torch.Tensor


def model_post(eps_xi, eps_r, p, R_xi, R_r, c_rec_r: float) -> torch.Tensor:
    """The postsynaptic factor of G_rec (SPEC §4): (R^ξᵀ ε_ξ + c_rec_r R^rᵀ ε_r) ⊙ p, (B, N)."""
    learn = bmm(eps_xi.unsqueeze(1), R_xi).squeeze(1)
    learn = learn + c_rec_r * eps_r.unsqueeze(-1) * R_r.squeeze(1)
    return learn * p


def model_factors(
    eps_xi: torch.Tensor,
    eps_r: torch.Tensor,
    p: torch.Tensor | None,
    e: torch.Tensor,
    s_bar: torch.Tensor,
    R_xi: torch.Tensor,
    R_r: torch.Tensor,
    c_rec_r: float,
) -> ModelFactors:
    """The factors of SPEC §4 from the errors ε_ξ (B, D), ε_r (B,), the pseudo-derivative p
    and the traces e, s̄ (B, N), with R_xi (B, D, N), R_r (B, 1, N); ``p`` None: W does not
    learn (post = None, only the readouts' factors)."""
    post = None if p is None else model_post(eps_xi, eps_r, p, R_xi, R_r, c_rec_r)
    return ModelFactors(post, e, s_bar, eps_xi, eps_r)


def recurrent_gradient(f: ModelFactors, out: torch.Tensor | None = None) -> torch.Tensor:
    """G_rec = outer(post, e) (SPEC §4), (B, N, N); the diagonal is not masked here."""
    if f.post is None:
        raise ValueError("recurrent_gradient: factors without post (W does not learn)")
    return outer(f.post, f.e, out=out)


def readout_gradients(
    f: ModelFactors, out: tuple[torch.Tensor | None, torch.Tensor | None] = (None, None)
) -> tuple[torch.Tensor, torch.Tensor]:
    """G_ξ = outer(ε_ξ, s̄) (B, D, N) and G_r = outer(ε_r, s̄) (B, 1, N) (SPEC §4)."""
    G_xi = outer(f.eps_xi, f.s_bar, out=out[0])
    G_r = outer(f.eps_r.unsqueeze(-1), f.s_bar, out=out[1])
    return G_xi, G_r


def model_gradients(
    eps_xi: torch.Tensor,
    eps_r: torch.Tensor,
    p: torch.Tensor,
    e: torch.Tensor,
    s_bar: torch.Tensor,
    R_xi: torch.Tensor,
    R_r: torch.Tensor,
    c_rec_r: float,
    out: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The world-model rule (SPEC §4)::

        G_rec = outer((R^ξᵀ ε_ξ + c_rec_r R^rᵀ ε_r) ⊙ p, e)
        G_ξ   = outer(ε_ξ, s̄),   G_r = outer(ε_r, s̄)

    Args: eps_xi (B, D), eps_r (B,), p, e, s_bar (B, N), R_xi (B, D, N), R_r (B, 1, N);
    ``out``: buffers (G_rec, G_xi, G_r) to write into instead of new tensors.
    Returns G_rec (B, N, N) (diagonal not masked here), G_xi (B, D, N), G_r (B, 1, N).
    """
    o = (None, None, None) if out is None else out
    f = model_factors(eps_xi, eps_r, p, e, s_bar, R_xi, R_r, c_rec_r)
    G_rec = recurrent_gradient(f, out=o[0])
    G_xi, G_r = readout_gradients(f, out=(o[1], o[2]))
    return G_rec, G_xi, G_r


def reward_baseline(
    r: torch.Tensor,
    b: torch.Tensor,
    var: torch.Tensor,
    beta: float,
    scale: bool,
    live: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The reward an imagined step credits, with a running baseline (``phases.dream_baseline``)::

        A_t = r_t - b   (scale: A_t / (σ + 1e-8))
        b ← β b + (1 - β) r_t;   σ² ← β σ² + (1 - β) (r_t - b_old)²

    r, b, var = σ² (B,); ``live`` (B,) bool: where False, A = 0 and b, σ² stay.
    Returns (A, b, σ²)."""
    d = r - b
    adv = d / (var.sqrt() + 1e-8) if scale else d
    b_new = beta * b + (1.0 - beta) * r
    var_new = beta * var + (1.0 - beta) * d * d
    if live is None:
        return adv, b_new, var_new
    return (
        torch.where(live, adv, torch.zeros_like(adv)),
        torch.where(live, b_new, b),
        torch.where(live, var_new, var),
    )


class PolicyTrace(NamedTuple):
    """Online policy-gradient state (SPEC §5): traces F and aggregates G."""

    F_rec: torch.Tensor  # (B, N, N)
    F_out: torch.Tensor  # (B, K, N)
    G_rec: torch.Tensor  # (B, N, N)
    G_out: torch.Tensor  # (B, K, N)


def policy_factors(
    action: torch.Tensor, pi: torch.Tensor, p: torch.Tensor, R_pi: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """δ = onehot(a) - π (B, K) and the postsynaptic factor (R^πᵀ δ) ⊙ p (B, N)."""
    delta = torch.nn.functional.one_hot(action, pi.shape[-1]).to(pi.dtype) - pi
    post = bmm(delta.unsqueeze(1), R_pi).squeeze(1) * p
    return delta, post


def policy_trace_step(
    tr: PolicyTrace,
    delta: torch.Tensor,
    post: torch.Tensor,
    e: torch.Tensor,
    s_bar: torch.Tensor,
    r: torch.Tensor,
    lam: float,
) -> PolicyTrace:
    """One step of the online form (SPEC §5)::

    F_rec ← λ F_rec + outer(post, e);   F_out ← λ F_out + outer(δ, s̄)
    G_rec += r F_rec;                   G_out += r F_out
    """
    F_rec = torch.baddbmm(tr.F_rec, post.unsqueeze(-1), e.unsqueeze(-2), beta=lam)
    F_out = torch.baddbmm(tr.F_out, delta.unsqueeze(-1), s_bar.unsqueeze(-2), beta=lam)
    rr = r.view(-1, 1, 1)
    return PolicyTrace(F_rec, F_out, tr.G_rec + rr * F_rec, tr.G_out + rr * F_out)


def discounted_future(
    r: torch.Tensor, lam: float, seg_end: torch.Tensor | None = None
) -> torch.Tensor:
    """c_t = Σ_{t' ≥ t} λ^{t'-t} r_{t'} along dim 0 of r (T, B), by the reverse recursion
    c_t = r_t + λ c_{t+1}; with ``seg_end`` (T,) bool, per contiguous segment: the sum stops
    at the end of t's segment (c_t = r_t where ``seg_end[t]``)."""
    c = torch.empty_like(r)
    acc = torch.zeros_like(r[0])
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + (0.0 if seg_end is not None and bool(seg_end[t]) else lam) * acc
        c[t] = acc
    return c


def td_errors(
    r: torch.Tensor, v: torch.Tensor, seg_end: torch.Tensor | None = None
) -> torch.Tensor:
    """δ_t = r_t + V_{t+1} - V_t along dim 0 of r, v (T, B) (the critic, γ = 1).

    An episode here is cut by time, not ended: at the last step of a segment (``seg_end``,
    or t = T - 1) V_{t+1} := V_t, so δ_t = r_t and Σ_t δ_t = Σ_t r_t + V_last - V_first."""
    nxt = torch.cat([v[1:], v[-1:]])
    if seg_end is not None:
        nxt = torch.where(seg_end[: len(v)].to(v.device).unsqueeze(-1), v, nxt)
    return r + nxt - v


def weighted_outer_sum(c: torch.Tensor, post: torch.Tensor, pre: torch.Tensor) -> torch.Tensor:
    """Σ_t c_t outer(post_t, pre_t): c (T, B) or (T, 1), post (T, B, M), pre (T, B, N);
    returns (B, M, N).

    One product per realization of (T, M) and (T, N) blocks laid out alike for every B (an
    einsum over (T, B, ·) would hand BLAS leading dimensions that grow with B, and so
    numbers that depend on the batch)."""
    P = (c.unsqueeze(-1) * post).transpose(0, 1).contiguous()  # (B, T, M)
    return bmm(P.transpose(1, 2), pre.transpose(0, 1).contiguous())


def policy_aggregate(
    post: torch.Tensor,
    pre: torch.Tensor,
    r: torch.Tensor,
    lam: float,
    seg_end: torch.Tensor | None = None,
) -> torch.Tensor:
    """The episode's aggregate in one product, exactly Σ_t r_t F_t of the online form::

        G = Σ_t c_t outer(post_t, pre_t),  c_t = Σ_{t' ≥ t} λ^{t'-t} r_{t'}

    Args: post (T, B, M), pre (T, B, N), r (T, B); ``seg_end`` as in
    :func:`discounted_future` (F ← 0 after each segment). Returns (B, M, N).
    """
    return weighted_outer_sum(discounted_future(r, lam, seg_end), post, pre)


class PolicyEvidence:
    """The agent's evidence G over one or more traces (segments), online or re-ordered.

    ``begin()`` starts a new trace (F ← 0); ``add()`` is one agent step; ``total()`` returns
    (G_rec, G_out). With ``fast=True`` the steps are kept and G is one product per window
    (:func:`policy_aggregate`, exact); with ``fast=False`` the online traces of
    :func:`policy_trace_step` run every step.

    ``carry_in(F_0)`` starts the first trace from F_0 instead of 0 (a dream that inherits the
    game's traces, SPEC §6a.2): F_t = λ^{t+1} F_0 + Σ_{t' ≤ t} λ^{t-t'} outer(post, pre), so
    the first trace adds (Σ_t λ^{t+1} r_t) F_0 to G. ``traces()`` is F after the last step.

    ``value`` (re-ordered form only): V(s̄) → (B,), kept at each step; each step then credits
    the TD error δ_t = r_t + V_t+1 - V_t instead of r_t (:meth:`credit`).
    """

    def __init__(self, B, N, K, capacity, lam, fast, device, dtype, value=None):
        self.B, self.N, self.K, self.lam, self.fast = B, N, K, lam, fast
        self.capacity, self.value = capacity, value
        kw = {"device": device, "dtype": dtype}
        if value is not None and not fast:
            raise ValueError("a value's credit δ_t needs the re-ordered form (fast=True)")
        self.v = torch.zeros(capacity, B, **kw) if value is not None else None
        if fast:
            self.post = torch.zeros(capacity, B, N, **kw)
            self.pre = torch.zeros(capacity, B, N, **kw)
            self.delta = torch.zeros(capacity, B, K, **kw)
            self.s_bar = torch.zeros(capacity, B, N, **kw)
            self.r = torch.zeros(capacity, B, **kw)
            self.seg_end = torch.zeros(capacity, dtype=torch.bool)
        else:
            z = torch.zeros(B, N, N, **kw)
            zo = torch.zeros(B, K, N, **kw)
            self.trace = PolicyTrace(z, zo, z.clone(), zo.clone())
        self.clear()

    def clear(self) -> None:
        """Forget all evidence (G ← 0) and start a trace."""
        self.n = 0
        self.F0: tuple[torch.Tensor, torch.Tensor] | None = None
        if self.fast:
            self.seg_end.zero_()
        else:
            self.trace = PolicyTrace(*(t.zero_() for t in self.trace))

    def begin(self) -> None:
        """Start a new trace (F ← 0); the evidence gathered so far is kept."""
        if self.fast:
            if self.n:
                self.seg_end[self.n - 1] = True
        else:
            self.trace = self.trace._replace(
                F_rec=torch.zeros_like(self.trace.F_rec), F_out=torch.zeros_like(self.trace.F_out)
            )

    def carry_in(self, F_rec: torch.Tensor, F_out: torch.Tensor) -> None:
        """Start the first trace from F_0 = (F_rec, F_out) instead of 0 (before any step)."""
        if self.n:
            raise RuntimeError("carry_in after a step")
        if self.fast:
            self.F0 = (F_rec, F_out)
        else:
            self.trace = self.trace._replace(F_rec=F_rec.clone(), F_out=F_out.clone())

    def _first_len(self) -> int:
        """Steps in the first trace (the one F_0 starts)."""
        ends = torch.nonzero(self.seg_end[: self.n]).flatten()
        return int(ends[0]) + 1 if len(ends) else self.n

    def traces(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(F_rec, F_out) after the last step: F = Σ_t λ^{n-1-t} outer(post_t, pre_t) over the
        last trace (+ λ^n F_0 when that trace is the first)."""
        if not self.fast:
            return self.trace.F_rec.clone(), self.trace.F_out.clone()
        n = self.n
        ends = torch.nonzero(self.seg_end[: max(n - 1, 0)]).flatten()
        t0 = int(ends[-1]) + 1 if len(ends) else 0
        w = self.lam ** torch.arange(n - 1 - t0, -1, -1, dtype=self.r.dtype)
        w = w.to(self.r.device).view(-1, 1)
        F_rec = weighted_outer_sum(w, self.post[t0:n], self.pre[t0:n])
        F_out = weighted_outer_sum(w, self.delta[t0:n], self.s_bar[t0:n])
        if self.F0 is not None and t0 == 0:
            F_rec = F_rec + self.lam**n * self.F0[0]
            F_out = F_out + self.lam**n * self.F0[1]
        return F_rec, F_out

    def add(self, delta, post, e, s_bar, r) -> None:
        """One agent step: δ (B, K), post = (R^πᵀ δ) ⊙ p (B, N), e, s̄ (B, N), reward r (B,);
        with a ``value``, V_t = value(s̄) is kept for the TD error."""
        if self.fast:
            if self.n >= self.capacity:
                raise RuntimeError("PolicyEvidence capacity exceeded")
            i = self.n
            if self.v is not None:
                self.v[i] = self.value(s_bar)
            self.post[i], self.pre[i], self.delta[i], self.s_bar[i], self.r[i] = (
                post,
                e,
                delta,
                s_bar,
                r,
            )
            self.n += 1
        else:
            self.trace = policy_trace_step(self.trace, delta, post, e, s_bar, r, self.lam)

    def credit(self) -> torch.Tensor:
        """What each step credits (n, B): its reward r_t, or with a value the TD error
        δ_t = r_t + V_{t+1} - V_t (:func:`td_errors`, per segment)."""
        r = self.r[: self.n]
        return r if self.v is None else td_errors(r, self.v[: self.n], self.seg_end[: self.n])

    def value_gradient(self, lam_V: float) -> torch.Tensor:
        """The critic's TD(λ) direction for R^V (B, 1, N), forward view (γ = 1)::

        Σ_t δ_t z_t = Σ_t c^V_t s̄_t,   z_t = Σ_{t' ≤ t} λ_V^{t-t'} s̄_{t'},
        c^V_t = Σ_{t' ≥ t} λ_V^{t'-t} δ_{t'}
        """
        n = self.n
        c = discounted_future(self.credit(), lam_V, self.seg_end[:n])
        return bmm(c.T.contiguous().unsqueeze(1), self.s_bar[:n].transpose(0, 1).contiguous())

    def total(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(G_rec (B, N, N), G_out (B, K, N)) of everything added since :meth:`clear`."""
        if not self.fast:
            return self.trace.G_rec, self.trace.G_out
        n = self.n
        if n == 0:
            return (
                self.post.new_zeros(self.B, self.N, self.N),
                self.post.new_zeros(self.B, self.K, self.N),
            )
        r = self.credit()
        # c once for both products (policy_aggregate twice would run the recursion twice)
        c = discounted_future(r, self.lam, self.seg_end[:n])
        G_rec = weighted_outer_sum(c, self.post[:n], self.pre[:n])
        G_out = weighted_outer_sum(c, self.delta[:n], self.s_bar[:n])
        if self.F0 is not None:  # G += (Σ_t λ^{t+1} r_t) F_0 over the first trace
            n1 = self._first_len()
            pw = self.lam ** torch.arange(1, n1 + 1, dtype=self.r.dtype).to(self.r.device)
            k = (r[:n1].T.contiguous() * pw).sum(-1).view(-1, 1, 1)  # per row: B-invariant
            G_rec = G_rec + k * self.F0[0]
            G_out = G_out + k * self.F0[1]
        return G_rec, G_out

"""Leaky integrate-and-fire dynamics of one module, batched over realizations (SPEC §2).

Pure functions over a :class:`LIFState` of (B, N) tensors. One step, in the authors' order::

    ŝ ← d_s ŝ + (1 - d_s) s                         (filtered previous spikes)
    v ← d_m v + (1 - d_m)(W ŝ + I + h) - w_res s    (reset with the previous spikes)
    e ← d_m e + (1 - d_m) ŝ                          (eligibility: spike response)
    s ← Θ(v - v_th)                                  (or Bernoulli(σ((v - v_th)/δv)))
    s̄ ← d_ro s̄ + (1 - d_ro) s                       (readout filter)

with d_x = exp(-Δt/τ_x).  Since ŝ is linear in s, so is its recurrent input: while W is
fixed, W ŝ_t = d_s W ŝ_{t-1} + (1 - d_s) W s_{t-1}, and W s is a sum over the few neurons
that spiked (:func:`spike_input`).  The state keeps ``Ws_hat`` = W ŝ for that recursion.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch


class LIFState(NamedTuple):
    """Dynamic state of one module, each (B, N)."""

    v: torch.Tensor
    s: torch.Tensor
    s_hat: torch.Tensor
    e: torch.Tensor
    s_bar: torch.Tensor
    Ws_hat: torch.Tensor
    """W ŝ, the recurrent input of the last step (zero at the start)."""


class LIFParameters(NamedTuple):
    """Constants of one step: decays d = exp(-Δt/τ), threshold, reset, constant input."""

    d_m: float
    d_s: float
    d_ro: float
    v_th: float
    V_0: float
    h: float
    w_res: float
    stochastic: bool
    dv: float
    dv_p: float

    @classmethod
    def from_config(cls, c) -> LIFParameters:
        """From a :class:`biodream.core.config.NeuronConfig`."""
        return cls(
            d_m=math.exp(-c.dt / c.tau_m),
            d_s=math.exp(-c.dt / c.tau_s),
            d_ro=math.exp(-c.dt / c.tau_ro),
            v_th=c.v_th,
            V_0=c.V_0,
            h=c.h,
            w_res=c.w_res,
            stochastic=c.stochastic,
            dv=c.dv,
            dv_p=c.dv_p,
        )


BMM_PER_ITEM = 1 << 16
"""From this many multiply-adds per item (M·K·P), :func:`bmm` runs one gemm per item."""


def bmm(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``torch.bmm(a, b)``, a (B, M, K) and b (B, K, P), with the same numbers for a
    realization alone as in a batch.

    On CPU, ATen hands a batch of one to a single gemm (MKL ``sgemm``) and a larger batch to
    MKL's batched gemm (``sgemm_batch``), and the two round differently (a few ulp). So each
    item takes one of the two whatever B is, chosen by its size alone: from
    ``BMM_PER_ITEM`` multiply-adds, one single-item product per item (the batched kernel is
    also the slower one there, e.g. W ŝ); below, the batched kernel, a batch of one run as
    two identical items (a stride-0 expand, no copy). The items of every caller are laid
    out alike for every B (plain or transposed matrices, leading dimensions free of B)."""
    if a.device.type != "cpu":
        return torch.bmm(a, b)
    B, M, K = a.shape
    if M * K * b.shape[-1] >= BMM_PER_ITEM:
        if B == 1:
            return torch.bmm(a, b)
        out = a.new_empty(B, M, b.shape[-1])
        for i in range(B):
            torch.bmm(a[i : i + 1], b[i : i + 1], out=out[i : i + 1])
        return out
    if B == 1:
        return torch.bmm(a.expand(2, -1, -1), b.expand(2, -1, -1))[:1]
    return torch.bmm(a, b)


def readout(R: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """R s per realization, R (B, K, N) and s (B, N) -> (B, K): a product and a sum over the
    contiguous last axis, whose rows are reduced alike for every B (and, for these few
    outputs, faster than bmm)."""
    return (R * s.unsqueeze(-2)).sum(-1)


ROW_BLOCK = 64
"""Rows of :func:`rowwise` are padded to a multiple of this many entries."""


def rowwise(fn, x: torch.Tensor) -> torch.Tensor:
    """``fn(x)`` for an elementwise ``fn`` over rows x (B, n), each row computed alike for
    every B.

    ATen's CPU kernels run a contiguous tensor in vector blocks (32 floats with AVX-512) and
    the remainder by a scalar loop; for ``torch.sigmoid`` the two differ in the last ulp, so
    the entries of a row that land in the remainder would depend on B. Padded to a multiple
    of ``ROW_BLOCK`` entries, every row starts at a block boundary and no entry is left over.
    """
    n = x.shape[-1]
    pad = -n % ROW_BLOCK
    if pad == 0 or x.device.type != "cpu":
        return fn(x)
    return fn(torch.nn.functional.pad(x, (0, pad)))[..., :n]


def lif_init(B: int, N: int, p: LIFParameters, *, device=None, dtype=None) -> LIFState:
    """State at the start of an episode or dream: v = V_0, s = ŝ = s̄ = e = 0."""
    z = torch.zeros(B, N, device=device, dtype=dtype)
    return LIFState(
        v=torch.full_like(z, p.V_0), s=z, s_hat=z.clone(), e=z.clone(), s_bar=z.clone(), Ws_hat=z
    )


def lif_step(
    state: LIFState,
    W: torch.Tensor,
    I: torch.Tensor,
    p: LIFParameters,
    u: torch.Tensor | None = None,
    Ws_hat: torch.Tensor | None = None,
) -> LIFState:
    """One Δt of the module: the five updates of SPEC §2 in order.

    Args:
        state: the previous state, (B, N) each.
        W: recurrent weights (B, N, N), ``W[b, i, j]`` from j to i, zero diagonal (the
            model keeps its diagonal with ``model.zero_diag=false``).
        I: external input current (B, N).
        u: uniforms (B, N) for stochastic spiking (needed only when ``p.stochastic``).
        Ws_hat: W ŝ when the caller already has it (a fused learning pass computes it).
    """
    s_hat = p.d_s * state.s_hat + (1.0 - p.d_s) * state.s
    if Ws_hat is None:
        Ws_hat = bmm(W, s_hat.unsqueeze(-1)).squeeze(-1)
    v = p.d_m * state.v + (1.0 - p.d_m) * (Ws_hat + I + p.h) - p.w_res * state.s
    e = p.d_m * state.e + (1.0 - p.d_m) * s_hat
    if p.stochastic:
        if u is None:
            raise ValueError("stochastic spiking needs uniforms u")
        s = (u < rowwise(torch.sigmoid, (v - p.v_th) / p.dv)).to(v.dtype)
    else:
        s = (v > p.v_th).to(v.dtype)
    s_bar = p.d_ro * state.s_bar + (1.0 - p.d_ro) * s
    return LIFState(v=v, s=s, s_hat=s_hat, e=e, s_bar=s_bar, Ws_hat=Ws_hat)


def spike_input(W_T: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """W s for binary spikes s (B, N), from W_T = Wᵀ (B, N, N) contiguous: the sum of the
    rows of W_T (columns of W) of the neurons that spiked, one gather for all B."""
    B, N = s.shape
    b, j = s.nonzero(as_tuple=True)
    rows = W_T.reshape(B * N, N).index_select(0, b * N + j)
    return torch.zeros_like(s).index_add_(0, b, rows)


def recurrent_input(state: LIFState, W_T: torch.Tensor, p: LIFParameters) -> torch.Tensor:
    """W ŝ of the next step from the last one, W fixed: d_s W ŝ + (1 - d_s) W s."""
    return p.d_s * state.Ws_hat + (1.0 - p.d_s) * spike_input(W_T, state.s)


def pseudo_derivative(v: torch.Tensor, p: LIFParameters) -> torch.Tensor:
    """p = σ(x)(1 - σ(x)), x = (v - v_th)/δv_p: the surrogate of ∂s/∂v (SPEC §2)."""
    sig = rowwise(torch.sigmoid, (v - p.v_th) / p.dv_p)
    return sig * (1.0 - sig)


def lif_window(
    state: LIFState, I: torch.Tensor, p: LIFParameters, K: int
) -> tuple[LIFState, torch.Tensor]:
    """K steps of :func:`lif_step` on the held input I with no recurrent input (W ŝ = 0) and
    deterministic spikes, in place on copies; the readout filtered once from the window's
    spike count n, s̄ ← d_ro s̄ + (1 - d_ro) n (``substeps``; the DYNAP-SE follow-up's read
    window). The same numbers as K calls of :func:`lif_step` (tested). Returns the state
    and the window's spike counts n (B, N)."""
    v, s, s_hat, e = (x.clone() for x in state[:4])
    n = torch.zeros_like(s)
    drive = (1.0 - p.d_m) * (I + p.h)
    for _ in range(K):
        s_hat.mul_(p.d_s).add_((1.0 - p.d_s) * s)
        v.mul_(p.d_m).add_(drive).sub_(p.w_res * s)
        e.mul_(p.d_m).add_((1.0 - p.d_m) * s_hat)
        s.copy_(v > p.v_th)
        n.add_(s)
    s_bar = p.d_ro * state.s_bar + (1.0 - p.d_ro) * n
    return LIFState(v=v, s=s, s_hat=s_hat, e=e, s_bar=s_bar, Ws_hat=torch.zeros_like(v)), n

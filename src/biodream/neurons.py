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
        """From a :class:`biodream.config.NeuronConfig`."""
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
        W: recurrent weights (B, N, N), ``W[b, i, j]`` from j to i, zero diagonal.
        I: external input current (B, N).
        u: uniforms (B, N) for stochastic spiking (needed only when ``p.stochastic``).
        Ws_hat: W ŝ when the caller already has it (a fused learning pass computes it).
    """
    s_hat = p.d_s * state.s_hat + (1.0 - p.d_s) * state.s
    if Ws_hat is None:
        Ws_hat = torch.bmm(W, s_hat.unsqueeze(-1)).squeeze(-1)
    v = p.d_m * state.v + (1.0 - p.d_m) * (Ws_hat + I + p.h) - p.w_res * state.s
    e = p.d_m * state.e + (1.0 - p.d_m) * s_hat
    if p.stochastic:
        if u is None:
            raise ValueError("stochastic spiking needs uniforms u")
        s = (u < torch.sigmoid((v - p.v_th) / p.dv)).to(v.dtype)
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
    sig = torch.sigmoid((v - p.v_th) / p.dv_p)
    return sig * (1.0 - sig)

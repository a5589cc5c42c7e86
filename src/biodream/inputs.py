"""What the networks read of a world state ξ: the input code (SPEC §7, issue 15 variant 6).

``scaled`` (the paper's): ξ_in = (ξ - offset) / scale, about [0, 1], one input per world
variable. ``population``: each ξ_in,k read by P units with Gaussian tuning curves whose
centres c_j = j / (P - 1), j = 0..P-1, tile [0, 1] (place-cell-like)::

    x_{k,j} = exp(-(ξ_in,k - c_j)² / (2 σ²)),   σ = width (default 1 / (P - 1))

so the networks' input has D·P entries, ordered k-major (the P units of ξ_0 first). The
model still predicts Δξ (D values); only what the networks read changes.
"""

from __future__ import annotations

import torch

CODES = ("scaled", "population")


def scaled(xi: torch.Tensor, offset: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """ξ_in = (ξ - offset) / scale."""
    return (xi - offset) / scale


def centres(units: int, like: torch.Tensor) -> torch.Tensor:
    """c_j = j / (P - 1), the preferred values of the P units of one variable."""
    return torch.linspace(0.0, 1.0, units, dtype=like.dtype, device=like.device)


def population(xi_in: torch.Tensor, c: torch.Tensor, width: float) -> torch.Tensor:
    """x_{k,j} = exp(-(ξ_in,k - c_j)² / (2 σ²)), (..., D) -> (..., D·P)."""
    d = xi_in.unsqueeze(-1) - c
    return torch.exp(-(d * d) / (2.0 * width * width)).flatten(-2)


def n_inputs(D: int, code: str = "scaled", units: int = 20) -> int:
    """Inputs per realization for D world variables: D, or D·P for the population code."""
    return D * units if code == "population" else D


class InputCode:
    """ξ → the networks' input, for one world's scaling and one code."""

    def __init__(self, offset, scale, code: str = "scaled", units: int = 20, width=None):
        if code not in CODES:
            raise ValueError(f"input code {code!r} (valid: {', '.join(CODES)})")
        self.offset, self.scale, self.code, self.units = offset, scale, code, units
        self.width = float(width) if width is not None else 1.0 / max(units - 1, 1)
        self.c = centres(units, offset) if code == "population" else None

    def __call__(self, xi: torch.Tensor) -> torch.Tensor:
        x = scaled(xi, self.offset, self.scale)
        return population(x, self.c, self.width) if self.c is not None else x

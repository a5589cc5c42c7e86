"""What the networks read of a world state ξ: the input code (SPEC §7, issue 15 variant 6).

``scaled`` (the paper's): ξ_in = (ξ - offset) / scale, about [0, 1], one input per world
variable. ``population``: each ξ_in,k read by P units with Gaussian tuning curves whose
centres c_j = j / (P - 1), j = 0..P-1, tile [0, 1] (place-cell-like)::

    x_{k,j} = exp(-(ξ_in,k - c_j)² / (2 σ²)),   σ = width (default 1 / (P - 1))

so the networks' input has D·P entries, ordered k-major (the P units of ξ_0 first). The
model still predicts Δξ (D values); only what the networks read changes. The DYNAP-SE
follow-up's place cells (issue 26 §2) move the centres (c_j = lo + j (hi - lo)/(P - 1)),
scale the peak (x ← g x) and quantize to its spike generators' rate levels (x ← q⌊x/q⌋).
"""

from __future__ import annotations

import torch

CODES = ("scaled", "population")


def scaled(xi: torch.Tensor, offset: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """ξ_in = (ξ - offset) / scale."""
    return (xi - offset) / scale


def centres(units: int, like: torch.Tensor, lo: float = 0.0, hi: float = 1.0) -> torch.Tensor:
    """c_j = lo + j (hi - lo) / (P - 1), the preferred values of the P units of one variable."""
    return torch.linspace(lo, hi, units, dtype=like.dtype, device=like.device)


def population(
    xi_in: torch.Tensor, c: torch.Tensor, width: float, gain: float = 1.0, quantum=None
) -> torch.Tensor:
    """x_{k,j} = g exp(-(ξ_in,k - c_j)² / (2 σ²)), then q⌊x/q⌋ with a quantum q;
    (..., D) -> (..., D·P)."""
    d = xi_in.unsqueeze(-1) - c
    x = torch.exp(-(d * d) / (2.0 * width * width)).flatten(-2)
    if gain != 1.0:
        x = gain * x
    if quantum is not None:
        x = quantum * torch.floor(x / quantum)
    return x


def n_inputs(D: int, code: str = "scaled", units: int = 20) -> int:
    """Inputs per realization for D world variables: D, or D·P for the population code."""
    return D * units if code == "population" else D


class InputCode:
    """ξ → the networks' input, for one world's scaling and one code."""

    def __init__(
        self, offset, scale, code: str = "scaled", units: int = 20, width=None,
        lo: float = 0.0, hi: float = 1.0, gain: float = 1.0, quantum: float | None = None,
    ):  # fmt: skip
        if code not in CODES:
            raise ValueError(f"input code {code!r} (valid: {', '.join(CODES)})")
        self.offset, self.scale, self.code, self.units = offset, scale, code, units
        self.width = float(width) if width is not None else (hi - lo) / max(units - 1, 1)
        self.gain, self.quantum = gain, quantum
        self.c = centres(units, offset, lo, hi) if code == "population" else None

    @classmethod
    def from_config(cls, offset, scale, c) -> InputCode:
        """From a :class:`biodream.config.InputConfig`."""
        return cls(offset, scale, c.code, c.units, c.width, c.centre_lo, c.centre_hi, c.gain,
                   c.quantum)  # fmt: skip

    def __call__(self, xi: torch.Tensor) -> torch.Tensor:
        x = scaled(xi, self.offset, self.scale)
        if self.c is None:
            return x
        return population(x, self.c, self.width, self.gain, self.quantum)

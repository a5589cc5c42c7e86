"""What the networks read of a world state ξ: the input code (SPEC §7).

The population code is variant 6 of docs/dreams-that-pay.md.

``scaled`` (the paper's): ξ_in = (ξ - offset) / scale, about [0, 1], one input per world
variable. ``population``: each ξ_in,k read by P units with Gaussian tuning curves whose
centres c_j = j / (P - 1), j = 0..P-1, tile [0, 1] (place-cell-like)::

    x_{k,j} = exp(-(ξ_in,k - c_j)² / (2 σ²)),   σ = width (default 1 / (P - 1))

so the networks' input has D·P entries, ordered k-major (the P units of ξ_0 first). The
model still predicts Δξ (D values); only what the networks read changes. The ``dynapse``
preset's place cells move the centres (c_j = lo + j (hi - lo)/(P - 1)),
scale the peak (x ← g x) and quantize to its spike generators' rate levels (x ← q⌊x/q⌋).
:class:`XiRange` is what the realizations have seen of ξ awake (where dreams are kept and
start).
"""

from __future__ import annotations

import numpy as np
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
        """From a :class:`biodream.core.config.InputConfig`."""
        return cls(offset, scale, c.code, c.units, c.width, c.centre_lo, c.centre_hi, c.gain,
                   c.quantum)  # fmt: skip

    def __call__(self, xi: torch.Tensor) -> torch.Tensor:
        x = scaled(xi, self.offset, self.scale)
        if self.c is None:
            return x
        return population(x, self.c, self.width, self.gain, self.quantum)

    @classmethod
    def of_world(cls, spec, c, dtype: torch.dtype, device) -> InputCode:
        """For a world's :class:`~biodream.worlds.base.WorldSpec` (its ``xi_offset``,
        ``xi_scale``) and a :class:`biodream.core.config.InputConfig`."""
        offset, scale = (
            torch.as_tensor(np.asarray(v, float), dtype=dtype).to(device)
            for v in (spec.xi_offset, spec.xi_scale)
        )
        return cls.from_config(offset, scale, c)


class XiRange:
    """What B realizations have seen of ξ awake (B, D) each: the range ``min`` .. ``max``
    (random dream starts are drawn in it) and ``start``, ξ_0 of the last awake game. Dreamed
    ξ is kept in the world's valid range ``spec.xi_low`` .. ``xi_high``, else in the range
    observed (:meth:`clip`)."""

    def __init__(self, spec, B: int, dtype: torch.dtype, device):
        D = spec.dim
        big = torch.full((B, D), float("inf"), dtype=dtype, device=device)
        self.min, self.max = big.clone(), -big
        self.start = torch.zeros(B, D, dtype=dtype, device=device)
        self.valid = None
        if spec.xi_low is not None:
            lo, hi = (
                torch.as_tensor(np.asarray(v), dtype=dtype).to(device).expand(B, -1)
                for v in (spec.xi_low, spec.xi_high)
            )
            self.valid = (lo, hi)

    def observe(self, xi: torch.Tensor, live: torch.Tensor) -> None:
        """min ← min(min, ξ), max ← max(max, ξ) where ``live`` (B,) bool."""
        torch.minimum(self.min, torch.where(live[:, None], xi, self.min), out=self.min)
        torch.maximum(self.max, torch.where(live[:, None], xi, self.max), out=self.max)

    def clip(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Where dreamed ξ is kept: the world's valid range, else the range observed awake."""
        return self.valid if self.valid is not None else (self.min, self.max)

    def draw(self, u: torch.Tensor) -> torch.Tensor:
        """ξ = min + u (max - min) for uniforms u (B, D): a random start in the range seen."""
        return self.min + u * (self.max - self.min)

"""``phases.dream_baseline``: a running reward baseline in dreams and plans.

The evidence of an imagined step gets r - b (or (r - b) / σ with
``phases.dream_baseline_scale``), :func:`biodream.core.plasticity.reward_baseline`; b and σ² are
one per realization, carried across dreams and games (checkpoint ``dream.baseline``,
``dream.baseline_var``)."""

from __future__ import annotations

import torch

from biodream.core.plasticity import reward_baseline
from biodream.core.variant import Variant


class Baseline(Variant):
    name = "baseline"

    def __init__(self, system, beta: float, scale: bool):
        z = torch.zeros(system.B, dtype=system.dtype, device=system.device)
        self.b, self.var = z.clone(), z + 1.0  # b, σ²
        self.beta, self.scale = beta, scale

    def credit(self, r, r_ev, live):
        adv, self.b, self.var = reward_baseline(r, self.b, self.var, self.beta, self.scale, live)
        return adv

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"dream.baseline": self.b, "dream.baseline_var": self.var}

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        self.b.copy_(t["dream.baseline"])
        self.var.copy_(t["dream.baseline_var"])


def make(system) -> Baseline | None:
    ph = system.cfg.phases
    if ph.dream_baseline is None:
        return None
    return Baseline(system, ph.dream_baseline, ph.dream_baseline_scale)

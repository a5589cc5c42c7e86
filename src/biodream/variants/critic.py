"""``agent.critic``: a value V = R^V s̄ (R^V from 0) that the agent's
evidence keeps per step, learning by TD(λ_V) from every real game, from game 0: one Adam
ascent step on R^V along Σ_t δ_t z_t of the game's steps
(:meth:`biodream.core.plasticity.PolicyEvidence.value_gradient`). Checkpointed under
``agent.critic.R_V`` and ``agent.critic.R_V.adam.*``."""

from __future__ import annotations

import numpy as np
import torch

from biodream.core.neurons import readout
from biodream.core.optimizers import BatchedAdam
from biodream.core.variant import Variant

PREFIX = "agent.critic."


class Critic(Variant):
    name = "critic"

    def __init__(self, system):
        c, B = system.cfg.agent, system.B
        self.R_V = torch.as_tensor(np.zeros((B, 1, c.N)), dtype=system.dtype)
        self.R_V = self.R_V.to(system.device).contiguous()
        self.opt = BatchedAdam({"R_V": (self.R_V, c.lr_V)}, system.cfg.adam)
        self.B, self.lam_V = B, c.lam_V

    def value(self, s_bar: torch.Tensor) -> torch.Tensor:
        """V = R^V s̄ (B,): the evidence credits the TD error δ_t = r_t + V_t+1 - V_t."""
        return readout(self.R_V, s_bar).reshape(self.B)

    has_value = True

    def wants_evidence(self, on: bool) -> bool:
        return True

    def after_game(self, system, hooks, ev, result, on: bool) -> None:
        if ev is None or ev.n == 0:
            return
        self.opt.grads["R_V"].copy_(ev.value_gradient(self.lam_V))
        self.opt.step()

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {PREFIX + "R_V": self.R_V}
        out.update({PREFIX + k: v for k, v in self.opt.state_tensors().items()})
        return out

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        self.opt.load_state_tensors(
            {k[len(PREFIX) :]: v for k, v in t.items() if k.startswith(PREFIX)}
        )
        self.R_V.copy_(t[PREFIX + "R_V"])


def make(system) -> Critic | None:
    return Critic(system) if system.cfg.agent.critic else None

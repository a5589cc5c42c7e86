"""``agent.dream_adam``: dream updates on their own Adam state (the same W^A and
R^π, their own moments), checkpointed under ``agent.dream.<name>.adam.*``."""

from __future__ import annotations

import torch

from biodream.core.optimizers import BatchedAdam
from biodream.core.variant import Variant

PREFIX = "agent.dream."


class DreamAdam(Variant):
    name = "dream_adam"

    def __init__(self, system):
        agent, c = system.agent, system.cfg.agent
        params = {"W": (agent.W, c.lr_W), "R_pi": (agent.R_pi, c.lr_R_pi)}
        self.opt = BatchedAdam(params, system.cfg.adam)

    def optimizer(self, dream: bool) -> BatchedAdam | None:
        return self.opt if dream else None

    def tensors(self) -> dict[str, torch.Tensor]:
        return {PREFIX + k: v for k, v in self.opt.state_tensors().items()}

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        self.opt.load_state_tensors(
            {k[len(PREFIX) :]: v for k, v in t.items() if k.startswith(PREFIX)}
        )


def make(system) -> DreamAdam | None:
    return DreamAdam(system) if system.cfg.agent.dream_adam else None

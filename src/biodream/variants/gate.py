"""``phases.dream_gate``: a dream updates the agent only while the model's recent awake error
is below its running median. The errors of every game so far are checkpointed
(``dream.gate_errors``)."""

from __future__ import annotations

import numpy as np
import torch

from biodream.core.variant import Variant

GATE_GAMES = 10
"""Games in the model's recent awake error."""


class Gate(Variant):
    name = "gate"

    def __init__(self, system):
        self.B, self.device = system.B, system.device
        self.errors = np.zeros((self.B, 0))  # model_xi_error per game
        self.open = np.ones(self.B, bool)

    def after_game(self, system, hooks, ev, result, on: bool) -> None:
        self.note(result.model_xi_error)

    def note(self, model_xi_error: np.ndarray) -> None:
        """Keep a game's model error (B,) and update the gate."""
        self.errors = np.concatenate([self.errors, model_xi_error[:, None]], 1)
        self._update()

    def _update(self) -> None:
        """open ⇔ m_g < median(m_0..m_g), m_g the mean model_xi_error of games g-9..g."""
        e = self.errors
        if e.shape[1] == 0:
            self.open = np.ones(self.B, bool)
            return
        c = np.cumsum(e, axis=1)
        n = np.arange(1, e.shape[1] + 1)
        lag = np.concatenate([np.zeros((self.B, GATE_GAMES)), c], 1)[:, : e.shape[1]]
        means = (c - lag) / np.minimum(n, GATE_GAMES)
        self.open = means[:, -1] < np.median(means, axis=1)

    def dream_mask(self) -> torch.Tensor:
        return torch.as_tensor(self.open, device=self.device)

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"dream.gate_errors": torch.as_tensor(self.errors.copy())}

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        self.errors = t["dream.gate_errors"].double().numpy().copy()
        self._update()


def make(system) -> Gate | None:
    return Gate(system) if system.cfg.phases.dream_gate else None

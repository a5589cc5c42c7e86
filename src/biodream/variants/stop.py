"""``phases.dream_stop_out_of_play``: from the step where a realization's ball, having been
in play, is out of play, its dreamed steps count no more: no evidence, no r to Σ r."""

from __future__ import annotations

import torch

from biodream.core.config import ConfigError
from biodream.core.variant import Variant
from biodream.worlds.base import IN_PLAY


class Stop(Variant):
    name = "stop"

    def __init__(self, in_play):
        self.in_play = in_play
        """ξ (B, D) → (B,) bool: the ball is in play (:data:`biodream.worlds.base.IN_PLAY`)."""

    def counter(self, system):
        seen = torch.zeros(system.B, dtype=torch.bool, device=system.device)

        def rule(xi: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
            nonlocal seen
            in_play = self.in_play(xi)
            seen = seen | in_play
            return live & (in_play | ~seen)

        return rule


def make(system) -> Stop | None:
    if not system.cfg.phases.dream_stop_out_of_play:
        return None
    in_play = IN_PLAY.get(system.spec.name)
    if in_play is None:
        raise ConfigError(
            f"phases.dream_stop_out_of_play: no ball-in-play test for world "
            f"{system.spec.name!r} (known: {', '.join(IN_PLAY)})"
        )
    return Stop(in_play)

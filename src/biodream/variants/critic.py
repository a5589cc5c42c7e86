"""``agent.critic`` (issue 15 variant 4): a value V = R^V s̄ that learns by TD(λ_V) from
every real game, from game 0 (:meth:`biodream.networks.Agent.learn_value`)."""

from __future__ import annotations

from ..hooks import Variant


class Critic(Variant):
    name = "critic"

    def wants_evidence(self, on: bool) -> bool:
        return True

    def after_game(self, system, ev, result, on: bool) -> None:
        if ev is not None:
            system.agent.learn_value(ev)


def make(system) -> Critic | None:
    return Critic() if system.cfg.agent.critic else None

"""``phases.replay_updates``: an equal-update control for dreaming: after each game's
update (from start_learn on), n more agent updates from the game's own evidence G again, as
a dream's update would be; no model use."""

from __future__ import annotations

from biodream.core.variant import Variant


class Replay(Variant):
    name = "replay"

    def __init__(self, n: int):
        self.n = n

    def wants_evidence(self, on: bool) -> bool:
        return on

    def after_game(self, system, hooks, ev, result, on: bool) -> None:
        if not on or ev is None:
            return
        G, opt = ev.total(), hooks.optimizer(dream=True)
        for _ in range(self.n):
            system.agent.update(*G, opt=opt)


def make(system) -> Replay | None:
    n = system.cfg.phases.replay_updates
    return Replay(n) if n else None

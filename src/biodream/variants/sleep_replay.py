"""``model.sleep_replay``: after each real game and before its dreams, K more passes of the
world model's own learning rule over the game's real transitions (more model
updates per real step, from a replay of the game's transitions during sleep).

Each pass resets the model and steps it on the game's inputs (c_a onehot(a_t), ξ_in,t) as
the awake game did, with the targets Δξ*_t = ξ_t+1 - ξ_t and r*_t = r_trace r*_t-1 + r_t
and one Adam step of SPEC §4 per step where the episode ran (and, with
``model.freeze_after``, while the model still learns). With deterministic spikes, one pass
from the weights the game started with is the game's own learning again (tested); stochastic
spikes draw on the replay's own stream. The
agent is not touched; the networks' dynamic state after the game is put back, so what
follows (dreams, the next game) differs only by the model's weights and Adam state."""

from __future__ import annotations

import torch

from biodream.core.networks import Transition
from biodream.core.phases import GameInputs, System, _u
from biodream.core.system import SLEEP_REPLAY
from biodream.core.variant import Variant


def replay_model(system: System, inputs: GameInputs, k: int) -> None:
    """Pass ``k`` of the sleep replay of the game ``inputs`` holds: the model (reset) steps
    on its S real transitions and learns on each live one (:meth:`WorldModel.observe`); its
    spikes draw on their own stream (game, ``SLEEP_REPLAY``, k)."""
    model = system.model
    S = inputs.action.shape[0]
    _, u_ms = system.spike_uniforms(S, inputs.game, SLEEP_REPLAY, k)
    frozen = system.cfg.model.freeze_after
    still = None
    if frozen is not None:
        still = torch.as_tensor(system.interactions < frozen, device=system.device)
    model.reset()
    for t in range(S):
        xi, live = inputs.xi[t], inputs.live[t]
        learn = live if still is None else live & still
        r = inputs.r[t]
        tr = Transition(xi, inputs.action[t], inputs.xi[t + 1], r, live, learn,
                        r.cpu().numpy(), live.cpu().numpy())  # fmt: skip
        model.observe(tr, system.xi_in(xi), system.delta_clip, _u(u_ms, t))


class SleepReplay(Variant):
    name = "sleep_replay"

    def __init__(self, passes: int):
        self.passes = passes

    def keeps(self, on: bool) -> set[str]:
        return {"inputs"}

    def after_game(self, system, hooks, ev, result, on: bool) -> None:
        inputs = result.carry.inputs
        if inputs is None:  # pragma: no cover - keeps() asks for them
            raise RuntimeError("sleep replay: the game's inputs were not kept")
        snap, r_star = system.model.snapshot(), system.model.r_star
        for k in range(self.passes):
            replay_model(system, inputs, k)
        system.model.restore_after_learning(snap, r_star)


def make(system) -> SleepReplay | None:
    n = system.cfg.model.sleep_replay
    return SleepReplay(n) if n else None

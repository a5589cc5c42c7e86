"""``phases.branch_dynamics=emulator`` and ``phases.branch_reward=emulator`` (the
ceiling of dreaming, :mod:`biodream.variants.ceiling`): a branched dream's source (the ``source``
hook) that runs the real emulator, restored (RNG included) to its state at the branch start
and stepped on the agent's actions. With the emulator's dynamics it moves ξ; with its reward
the dream credits r*_t = r_trace r*_t-1 + r_t of the emulator's rewards, r* carried from the
real game at the branch start. An emulator episode that ends stops its realization's
evidence. The real worlds are put back afterwards; the emulator's steps are counted."""

from __future__ import annotations

import numpy as np
import torch

from biodream.core.phases import ModelWorld
from biodream.core.plasticity import reward_trace
from biodream.core.variant import Variant
from biodream.worlds.base import step_all


def r_star_before(rewards: torch.Tensor, L: torch.Tensor, r_trace: float) -> torch.Tensor:
    """r* of the real game just before its step L_b (B,): Σ_{s<L} r_trace^(L-1-s) r_s, the
    value the model's reward target had there (``rewards`` (S, B), r* = 0 at the game start)."""
    S, B = rewards.shape
    s = torch.arange(S, device=rewards.device).unsqueeze(1)
    before = s < L.to(rewards.device).unsqueeze(0)
    expo = (L.to(rewards.device).unsqueeze(0) - 1 - s).clamp(min=0).to(rewards.dtype)
    w = torch.where(before, torch.as_tensor(r_trace, dtype=rewards.dtype) ** expo, 0.0)
    return (w * rewards).sum(0)


class EmulatorSource:
    """The emulator beside (or instead of) the model in one branched dream."""

    def __init__(self, system, start, carry, dynamics: bool, reward: bool):
        if carry.states is None:
            raise RuntimeError("ceiling branch: the game's emulator states were not kept")
        states, rewards = carry.states
        self.system, self.dynamics, self.reward = system, dynamics, reward
        self.model = ModelWorld(system, system.cfg.phases.dream_clip)
        self.saved = [w.clone_state() for w in system.worlds]  # the real game, put back
        for b, w in enumerate(system.worlds):
            w.restore_state(states[min(int(start.j[b]), len(states) - 1)][b])
        self.r_star = r_star_before(rewards, start.L, system.cfg.model.r_trace)
        self.over = np.zeros(system.B, bool)  # the emulator's episode has ended
        self.sim = np.zeros(system.B, np.int64)
        self.trace: dict | None = None

    def counters(self) -> list:
        return [self._running]

    def _running(self, xi: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        return live & torch.as_tensor(~self.over, device=self.system.device)

    def step(self, xi, a, dxi_hat, r_hat) -> tuple[torch.Tensor, torch.Tensor]:
        system = self.system
        run = np.flatnonzero(~self.over)
        a_np = a.cpu().numpy()
        nxt = xi.detach().cpu().numpy().astype(np.float64)
        r_np = np.zeros(system.B)
        worlds = [system.worlds[b] for b in run]
        for b, (x, rb, done) in zip(run, step_all(worlds, a_np[run].tolist()), strict=True):
            nxt[b], r_np[b], self.over[b] = x, rb, done
        self.sim[run] += 1
        self.r_star = reward_trace(self.r_star, system.tensor(r_np), system.cfg.model.r_trace)
        if self.trace is not None:
            self.trace.setdefault("xi_true", []).append(nxt.copy())
            self.trace.setdefault("r_true", []).append(r_np.copy())
        xi_next, r = self.model.step(xi, a, dxi_hat, r_hat)
        if self.dynamics:
            xi_next = system.tensor(nxt)
        return xi_next, self.r_star if self.reward else r

    def close(self, result) -> None:
        """Put the real worlds back; add the emulator's steps to ``result.dream_sim_steps``."""
        for w, state in zip(self.system.worlds, self.saved, strict=True):
            w.restore_state(state)
        if result is not None:
            if result.dream_sim_steps is None:
                result.dream_sim_steps = np.zeros(self.system.B, np.int64)
            result.dream_sim_steps += self.sim


class Emulator(Variant):
    name = "emulator"

    def __init__(self, dynamics: bool, reward: bool):
        self.dynamics, self.reward = dynamics, reward

    def keeps(self, on: bool) -> set[str]:
        return {"states"} if on else set()

    def source(self, system, start, carry) -> EmulatorSource:
        return EmulatorSource(system, start, carry, self.dynamics, self.reward)


def make(system) -> Emulator | None:
    ph = system.cfg.phases
    dyn, rew = ph.branch_dynamics == "emulator", ph.branch_reward == "emulator"
    if not (dyn or rew) or not ph.dream_branch:
        return None
    return Emulator(dyn, rew)

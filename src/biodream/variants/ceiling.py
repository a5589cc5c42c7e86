"""The ceiling of dreaming: branched dreams in a world model that is never wrong.

A branched dream (``phases.dream_branch``, :func:`biodream.variants.branch.branch`) starts from a
real state of the game just played and imagines ``T_branch`` steps in the learned model.
Two options take its parts apart:

- ``phases.branch_dynamics=emulator``: ξ is moved by the real emulator, restored (RNG
  included) to its state at the branch start and stepped on the agent's own actions;
- ``phases.branch_reward=emulator``: the dream credits the true reward, in the form the model's
  r̂ learns it (the trace r*_t = r_trace r*_t-1 + r_t of the emulator's rewards on the same
  actions from the same state, r* carried from the real game at the branch start); with
  the model's dynamics the emulator runs alongside on the same actions.

Everything else is the branched dream's: the same starts (keyed stream ``BRANCH``), count,
length, warm-up on the game's real inputs, the agent's traces rule, its update and Adam
state; the model is stepped on the inputs the agent sees (so with the emulator's dynamics
and the model's reward, r̂ is read on the true states). With both options at ``model`` this
is :func:`biodream.variants.branch.branch` exactly (tested). The emulator is the
branched dream's source, :mod:`biodream.variants.emulator`. The emulator's steps are counted in
metrics.csv's ``dream_sim_steps`` (they are not agent interactions, and not free); the real
worlds are put back afterwards, so the next real game is the one it would have been.
This is an instrument, not a method: it asks whether the model is the bottleneck.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from biodream.core.config import Config
from biodream.core.phases import Carry, System
from biodream.core.variant import Variants
from biodream.variants.branch import branch as _branch
from biodream.variants.emulator import r_star_before

__all__ = ["branch", "r_star_before", "rollout", "uses_emulator"]


def uses_emulator(cfg: Config) -> bool:
    """Whether the run's branched dreams step the real emulator."""
    ph = cfg.phases
    return ph.branch_dynamics == "emulator" or ph.branch_reward == "emulator"


def branch(
    system: System, hooks: Variants, game: int, k: int, carry: Carry, res=None
) -> np.ndarray:
    """Branched dream k after game ``game`` (``hooks``: the run's variants), its dynamics and
    reward as ``phases.branch_dynamics`` and ``phases.branch_reward`` say (module docstring).
    Adds the emulator steps taken to ``res.dream_sim_steps`` (a
    :class:`biodream.core.phases.GameResult`) when given. Returns the credited Σ r (B,): Σ r̂,
    or Σ r* with the true reward."""
    return _branch(system, hooks, game, k, carry, res)


def rollout(
    system: System, hooks: Variants, game: int, k: int, carry: Carry, trace: dict | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The dream of :func:`branch`; returns (Σ credited r (B,), emulator steps (B,)).

    ``trace``, if a dict, receives per step (lists of (B, ...) numpy arrays): ``xi`` the ξ
    the agent read, ``action``, ``r_hat``, ``dxi_hat``, ``credit`` (the reward credited),
    and with the emulator ``xi_true`` (its ξ after the step) and ``r_true``; and ``start``
    (the agent step j of each realization)."""
    sim = SimpleNamespace(dream_sim_steps=None)
    ret = _branch(system, hooks, game, k, carry, sim, trace)
    steps = sim.dream_sim_steps
    return ret, np.zeros(system.B, np.int64) if steps is None else steps

"""``phases.dream_branch``: short dreams branched from real states after each game
(MBPO-like). Each starts at an agent step j drawn uniformly among the game's; both networks
replay the game's real inputs before it without learning (:func:`branch_start`), then
T_branch imagined steps (as a dream: e reset, clip and the variants' step rules as the dream
options say), F from 0, and an agent update (:func:`branch`). What moves ξ and gives the
reward is the model's unless a variant's ``source`` hook says otherwise (the ceiling)."""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np
import torch

from biodream.core.neurons import LIFState
from biodream.core.phases import (
    ACTION,
    BRANCH,
    XI0,
    Carry,
    GameInputs,
    System,
    Uniforms,
    _u,
    imagine,
)
from biodream.core.recording import NullRecorder
from biodream.core.variant import Variant, Variants

WARMUP_CACHE = True
"""Read the model's warm-up from :func:`model_warmup` (False: step it in every branch, as
before; the tests compare the two)."""


def shifted(u: torch.Tensor | None, shift: torch.Tensor) -> torch.Tensor | None:
    """Per-step uniforms (S, B, N) delayed by ``shift`` (B,) steps per realization: row i of
    realization b is its own step i - shift_b (clamped at 0), so its draws do not depend on
    the other realizations' delays."""
    if u is None:
        return None
    i = torch.arange(u.shape[0], device=u.device).unsqueeze(1)
    idx = (i - shift.to(u.device).unsqueeze(0)).clamp_(min=0)
    return u.gather(0, idx.unsqueeze(-1).expand(-1, -1, u.shape[-1]))


def _masked(mod, old, live: torch.Tensor) -> None:
    """Keep ``old`` (a LIFState) where ``live`` (B,) is False: that realization did not step."""
    m = live.view(-1, 1)
    mod.state = type(old)(*(torch.where(m, n, o) for n, o in zip(mod.state, old, strict=True)))


class BranchStart(NamedTuple):
    """Where a branched dream starts, after its warm-up (:func:`branch_start`)."""

    xi: torch.Tensor
    """(B, D) the real ξ of agent step j, the dream's first state."""
    j: np.ndarray
    """(B,) the agent step of each realization's branch point."""
    L: torch.Tensor
    """(B,) the real steps replayed (T_startup + j, clamped to the game)."""
    u: Uniforms
    """The dream's uniforms; ``u.t0`` = max L, the steps of the warm-up."""


_WARM: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Per world model, its :func:`model_warmup` of the last game asked for: (inputs, the
model's :meth:`~biodream.core.networks.SpikingModule.dynamics_key`, states)."""


def model_warmup(system: System, inputs: GameInputs) -> LIFState:
    """The model's states along a game's real inputs, reset at the start and not learning:
    field f (S+1, B, N), row c the state after its first c steps (a_t, ξ_t). The model's
    weights do not change between a game's branched dreams (the model learns awake only),
    so one pass serves every branch of the game: a branch starting after L_b real steps
    takes row L_b of realization b, the state its own warm-up would reach (each row of a
    batch step is that realization's alone; ``tests/variants/test_dream_variants.py``). Kept until
    another game's inputs or other weights ask for it."""
    model = system.model
    key = model.dynamics_key()
    hit = _WARM.get(model)
    if hit is not None and hit[0] is inputs and hit[1] == key:
        return hit[2]
    model.reset()
    states = [model.state]
    for t in range(inputs.action.shape[0]):
        model.predict(inputs.action[t], system.xi_in(inputs.xi[t]))
        states.append(model.state)
    warm = LIFState(*(torch.stack(f) for f in zip(*states, strict=True)))
    _WARM[model] = (inputs, key, warm)
    return warm


def branch_start(system: System, game: int, k: int, carry: Carry) -> BranchStart:
    """The start of branched dream k after game ``game``: per realization, a start j ~
    U{0..n-1} over the game's n agent steps (keyed stream); both networks (reset) replay the
    game's real inputs (``carry.inputs``) before it without learning: the model steps on
    (a_t, ξ_t) for the T_startup + j real steps, the agent on ξ_t for its j steps.
    Realizations start their replay late by the difference of lengths, so that all branch
    points align. With deterministic model spikes the model's replay is read from
    :func:`model_warmup` (the same states, computed once per game), and the steps where
    every agent idles are skipped but the first (which only sets the agent's W ŝ path)."""
    ph = system.cfg.phases
    agent, model = system.agent, system.model
    if carry.inputs is None:
        raise RuntimeError("branch: the game's inputs were not kept (phases.dream_branch = 0?)")
    xs, acts, n_agent = carry.inputs.xi, carry.inputs.action, carry.inputs.steps
    rows = torch.arange(system.B, device=system.device)
    u = system.streams.uniform((), game, BRANCH, k, XI0)
    j = np.minimum((u * n_agent).astype(np.int64), np.maximum(n_agent - 1, 0).astype(np.int64))
    L = torch.as_tensor(ph.T_startup + j, device=system.device)  # real steps replayed
    L = L.clamp(max=xs.shape[0] - 1)
    n = int(L.max())
    shift = n - L  # realization b idles for the first shift_b steps
    steps = n + ph.T_branch
    u_as, u_ms = (shifted(x, shift) for x in system.spike_uniforms(steps, game, BRANCH, k))
    u_act = system.tensor(
        system.streams.uniform((ph.T_branch,), game, BRANCH, k, ACTION)
    ).T.contiguous()
    warm = model_warmup(system, carry.inputs) if u_ms is None and WARMUP_CACHE else None
    agent.reset()
    model.reset()
    for i in range(n):
        if warm is not None and 0 < i < ph.T_startup:
            continue  # every agent idles (t <= i < T_startup) and the model is read: no-op
        t = i - shift  # each realization's own real step
        idx = t.clamp(min=0)
        xi_in = system.xi_in(xs[idx, rows])
        old = agent.state
        agent.step(xi_in, _u(u_as, i))
        _masked(agent, old, t >= ph.T_startup)  # the agent did not step in the start-up
        if warm is None:
            old = model.state
            model.predict(acts[idx, rows], xi_in, _u(u_ms, i))
            _masked(model, old, t >= 0)
    if warm is not None and n > 0:
        model.set_state(LIFState(*(f[L, rows] for f in warm)))
    return BranchStart(xs[L, rows], j, L, Uniforms(u_act, u_as, u_ms, n))


class _Trace(NullRecorder):
    """Per step of a branched dream, into ``trace`` (lists of (B, ...) numpy arrays): ``xi``
    the ξ the agent read, ``action``, ``r_hat``, ``dxi_hat``, ``credit`` (the dream
    source's reward, r̂ or the emulator's r*, before the variants' ``credit`` hook adjusts it
    and the stop masks it)."""

    def __init__(self, trace: dict):
        self.trace = trace

    def step(self, system, xi, action, reward, pi, dxi_hat, r_hat, agent_stepped: bool) -> None:
        for key, v in (("xi", xi), ("action", action), ("r_hat", r_hat),
                       ("dxi_hat", dxi_hat), ("credit", reward)):  # fmt: skip
            self.trace.setdefault(key, []).append(v.detach().cpu().numpy().copy())


def branch(
    system: System,
    hooks: Variants,
    game: int,
    k: int,
    carry: Carry,
    result=None,
    trace: dict | None = None,
) -> np.ndarray:
    """Branched dream k after game ``game`` (module docstring), under the run's variants
    ``hooks``. A source that steps the
    emulator adds its steps to ``result.dream_sim_steps`` (a
    :class:`biodream.core.phases.GameResult`) when given. ``trace``, if a dict, receives the
    dream's steps (:class:`_Trace`, and the source's own entries) and ``start`` (the agent
    step j of each realization). Returns the credited Σ r (B,)."""
    cfg, ph = system.cfg, system.cfg.phases
    st = branch_start(system, game, k, carry)
    ev = system.evidence(ph.T_branch, hooks.value_fn) if cfg.agent.learn_dream else None
    src = hooks.source(system, st, carry)
    rec = None if trace is None else _Trace(trace)
    try:
        if src is not None:
            src.trace = trace
        _, ret = imagine(system, hooks, st.xi, ev, st.u, rec, dreaming=True, source=src)
    finally:
        if src is not None:
            src.close(result)
    if trace is not None:
        trace["start"] = st.j
    if ev is not None:
        system.agent.update(*ev.total(), mask=hooks.dream_mask(), opt=hooks.optimizer(dream=True))
    return ret.cpu().numpy()


class Branch(Variant):
    name = "branch"
    more_dreams = True

    def __init__(self, n: int):
        self.n = n

    def keeps(self, on: bool) -> set[str]:
        return {"inputs"} if on else set()

    def dream_more(self, system, hooks, game, carry, result, ret) -> None:
        for k in range(self.n):
            ret += branch(system, hooks, game, k, carry, result)


def make(system) -> Branch | None:
    n = system.cfg.phases.dream_branch
    return Branch(n) if n else None

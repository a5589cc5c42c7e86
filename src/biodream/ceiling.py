"""The ceiling of dreaming (issue 25): branched dreams in a world model that is never wrong.

A branched dream (``phases.dream_branch``, :func:`biodream.phases.branch`) starts from a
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
is :func:`biodream.phases.branch` exactly (tested). The emulator's steps are counted in
metrics.csv's ``dream_sim_steps`` (they are not agent interactions, and not free); the real
worlds are put back afterwards, so the next real game is the one it would have been.
This is an instrument, not a method: it asks whether the model is the bottleneck.
"""

from __future__ import annotations

import numpy as np
import torch

from .config import Config
from .phases import System, _u, branch_start
from .plasticity import reward_baseline
from .worlds.base import step_all


def uses_emulator(cfg: Config) -> bool:
    """Whether the run's branched dreams step the real emulator (issue 25)."""
    ph = cfg.phases
    return ph.branch_dynamics == "emulator" or ph.branch_reward == "emulator"


def r_star_before(rewards: torch.Tensor, L: torch.Tensor, r_trace: float) -> torch.Tensor:
    """r* of the real game just before its step L_b (B,): Σ_{s<L} r_trace^(L-1-s) r_s, the
    value the model's reward target had there (``rewards`` (S, B), r* = 0 at the game start)."""
    S, B = rewards.shape
    s = torch.arange(S, device=rewards.device).unsqueeze(1)
    before = s < L.to(rewards.device).unsqueeze(0)
    expo = (L.to(rewards.device).unsqueeze(0) - 1 - s).clamp(min=0).to(rewards.dtype)
    w = torch.where(before, torch.as_tensor(r_trace, dtype=rewards.dtype) ** expo, 0.0)
    return (w * rewards).sum(0)


def branch(system: System, game: int, k: int, res=None) -> np.ndarray:
    """Branched dream k after game ``game``, its dynamics and reward as ``phases.branch_dynamics``
    and ``phases.branch_reward`` say (module docstring). Adds the emulator steps taken to
    ``res.dream_sim_steps`` (a :class:`biodream.phases.GameResult`) when given. Returns the
    credited Σ r (B,): Σ r̂, or Σ r* with the true reward."""
    ret, sim = rollout(system, game, k)
    if res is not None:
        if res.dream_sim_steps is None:
            res.dream_sim_steps = np.zeros(system.B, np.int64)
        res.dream_sim_steps += sim
    return ret


def rollout(
    system: System, game: int, k: int, trace: dict | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The dream of :func:`branch`; returns (Σ credited r (B,), emulator steps (B,)).

    ``trace``, if a dict, receives per step (lists of (B, ...) numpy arrays): ``xi`` the ξ
    the agent read, ``action``, ``r_hat``, ``dxi_hat``, ``credit`` (the reward credited),
    and with the emulator ``xi_true`` (its ξ after the step) and ``r_true``; and ``start``
    (the agent step j of each realization)."""
    cfg, ph = system.cfg, system.cfg.phases
    emu = uses_emulator(cfg)
    if emu and system.game_states is None:
        raise RuntimeError("ceiling branch: the game's emulator states were not kept")
    st = branch_start(system, game, k)  # the branched dream's start and warm-up
    j, L = st.j, st.L
    ev = system.evidence(ph.T_branch) if cfg.agent.learn_dream else None

    saved, r_star = None, None
    if emu:
        assert system.game_states is not None
        states, rewards = system.game_states
        saved = [w.clone_state() for w in system.worlds]  # the real game, put back below
        for b, w in enumerate(system.worlds):
            w.restore_state(states[min(int(j[b]), len(states) - 1)][b])
        r_star = r_star_before(rewards, L, cfg.model.r_trace)
    try:
        ret, sim = _steps(system, st.xi, ev, st.u_act, st.u_as, st.u_ms, st.t0, r_star, trace)
    finally:
        if saved is not None:
            for w, state in zip(system.worlds, saved, strict=True):
                w.restore_state(state)
    if trace is not None:
        trace["start"] = j
    if ev is not None:
        system.agent.update(*ev.total(), mask=system.dream_mask(), dream=True)
    return ret.cpu().numpy(), sim


def _steps(system: System, xi, ev, u_act, u_as, u_ms, t0: int, r_star, trace):
    """The T_branch steps: :func:`biodream.phases.imagine` (clip, e reset, stop, baseline as
    the dream options say) with ξ and the credited reward taken from the emulator where the
    options say so. An emulator episode that ends stops its realization's evidence."""
    ph = system.cfg.phases
    agent, model = system.agent, system.model
    emu_xi, true_r = ph.branch_dynamics == "emulator", ph.branch_reward == "emulator"
    emu = emu_xi or true_r
    lo, hi = system.clip_range()
    ret = torch.zeros(system.B, dtype=system.dtype, device=system.device)
    sim = np.zeros(system.B, np.int64)
    over = np.zeros(system.B, bool)  # the emulator's episode has ended
    live = seen = None
    stop = ph.dream_stop_out_of_play and system.in_play is not None
    if stop or emu:
        live = torch.ones(system.B, dtype=torch.bool, device=system.device)
        seen = torch.zeros_like(live)
    for i in range(ph.T_branch):
        if live is not None and seen is not None:
            if stop:
                in_play = system.in_play(xi)
                seen = seen | in_play
                live = live & (in_play | ~seen)
            if emu:
                live = live & torch.as_tensor(~over, device=system.device)
        if ph.dream_reset_eligibility:
            for mod in (agent, model):
                mod.state = mod.state._replace(e=torch.zeros_like(mod.state.e))
        xi_in = system.xi_in(xi)
        a, pi = agent.act(xi_in, u_act[i], _u(u_as, t0 + i))
        dxi_hat, r_hat = model.predict(a, xi_in, _u(u_ms, t0 + i))
        credit = r_hat
        if emu:
            run = np.flatnonzero(~over)
            a_np = a.cpu().numpy()
            nxt = xi.detach().cpu().numpy().astype(np.float64)
            r_np = np.zeros(system.B)
            worlds = [system.worlds[b] for b in run]
            for b, (x, r, done) in zip(run, step_all(worlds, a_np[run].tolist()), strict=True):
                nxt[b], r_np[b], over[b] = x, r, done
            sim[run] += 1
            r_true = system.tensor(r_np)
            r_star = system.cfg.model.r_trace * r_star + r_true
            if true_r:
                credit = r_star
        r_live = credit if live is None else torch.where(live, credit, torch.zeros_like(credit))
        if ev is not None:
            r_ev = r_live
            if ph.dream_baseline is not None:
                r_ev, system.r_base, system.r_var = reward_baseline(
                    credit, system.r_base, system.r_var, ph.dream_baseline,
                    ph.dream_baseline_scale, live,
                )  # fmt: skip
            agent.accumulate(ev, a, pi, r_ev, live)
        if trace is not None:
            for key, v in (("xi", xi), ("action", a), ("r_hat", r_hat), ("dxi_hat", dxi_hat),
                           ("credit", credit)):  # fmt: skip
                trace.setdefault(key, []).append(v.detach().cpu().numpy().copy())
            if emu:
                trace.setdefault("xi_true", []).append(nxt.copy())
                trace.setdefault("r_true", []).append(r_np.copy())
        if emu_xi:
            xi = system.tensor(nxt)
        elif ph.dream_clip:
            xi = torch.minimum(torch.maximum(xi + dxi_hat, lo), hi)
        else:
            xi = xi + dxi_hat
        ret += r_live
    return ret, sim

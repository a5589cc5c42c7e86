"""The paper's verbs: ``awake`` (a real game), ``dream`` (the model replaces the world) and
``plan`` (short imagined futures inside an awake game), over B realizations at once (SPEC §6).

:class:`System` (and the stream keys) live in :mod:`biodream.core.system` and are importable here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from biodream.core.networks import Agent, ModelStep, Transition, WorldModel
from biodream.core.plasticity import PolicyEvidence
from biodream.core.recording import NullRecorder
from biodream.core.system import (  # noqa: F401  (re-exported: the old names stay importable here)
    ACTION,
    AGENT_SPIKES,
    AWAKE,
    BRANCH,
    DREAM,
    INIT,
    MODEL_SPIKES,
    PLAN,
    SHARED,
    WORLD,
    XI0,
    Streams,
    System,
)
from biodream.core.variant import Variants
from biodream.worlds.base import World, step_all

if TYPE_CHECKING:
    from biodream.core.config import Config


class Schedule(NamedTuple):
    """When the agent learns around one real game (:func:`update_schedule`)."""

    learning: bool
    """game >= ``agent.start_learn``: the game's evidence counts, it plans, it dreams."""
    awake_pg: bool
    """The awake game's policy gradient: learning and ``agent.learn_awake``."""
    inherit: bool
    """The game keeps its traces F for the dreams that inherit them (SPEC §6a.2)."""
    n_fut: int
    """Planning horizon this game (0: no planning before start_learn)."""
    plan_pg: bool
    """Planning's evidence updates the agent (``agent.learn_dream``)."""
    dreams: bool
    """Dreams may follow the game: from start_learn, or from game 0 where the paper's
    dreams take SPEC §6b.1's steps on G = 0 (``update_every_episode``)."""
    dream_pg: bool
    """A dream's policy gradient: learning and ``agent.learn_dream``."""
    empty_step: bool
    """An Adam step on G = 0 where an episode gives no evidence (SPEC §6b.1:
    ``agent.update_every_episode``; after an awake game from game 1 on, after every dream)."""


def update_schedule(game: int, cfg: Config) -> Schedule:
    """What the agent's updates do around real game ``game`` under ``cfg``: the one place
    where start_learn, learn_awake/learn_dream and SPEC §6b.1's empty steps are decided
    (awake, dream, branched dreams and planning read it). Variants add to it by their hooks
    (``wants_evidence``, ``more_dreams``, ``dream_mask``)."""
    a, ph = cfg.agent, cfg.phases
    on = game >= a.start_learn
    return Schedule(
        learning=on,
        awake_pg=on and a.learn_awake,
        inherit=on and a.learn_dream and ph.n_dreams > 0 and not ph.dream_reset_traces,
        n_fut=ph.n_fut if on else 0,
        plan_pg=a.learn_dream,
        dreams=on or bool(ph.n_dreams and a.update_every_episode),
        dream_pg=on and a.learn_dream,
        empty_step=a.update_every_episode,
    )


def _u(u: torch.Tensor | None, t: int) -> torch.Tensor | None:
    return None if u is None else u[t]


# ----------------------------------------------------------------------------- carries


class GameInputs(NamedTuple):
    """What an awake game saw, for the dreams that replay it (branched dreams)."""

    xi: torch.Tensor
    """(S+1, B, D) ξ before each of the game's S steps and after the last."""
    action: torch.Tensor
    """(S, B) the actions applied."""
    steps: np.ndarray
    """(B,) the game's agent steps."""
    r: torch.Tensor
    """(S, B) the reward of each step (0 where the episode had ended)."""
    live: torch.Tensor
    """(S, B) bool: the episode was running before the step."""
    game: int
    """The game these are the inputs of (the key of its replays' random streams)."""


class Carry(NamedTuple):
    """What an awake game (and each dream) hands to the dreams after it (SPEC §6a.2)."""

    F: tuple[torch.Tensor, torch.Tensor] | None = None
    """The traces (F_rec, F_out) a dream inherits (``phases.dream_reset_traces`` false)."""
    inputs: GameInputs | None = None
    """The game's inputs, kept where a variant asks for ``"inputs"``."""
    states: tuple[list[list], torch.Tensor] | None = None
    """Where a variant asks for ``"states"`` (the ceiling dreams): the worlds'
    :meth:`~biodream.worlds.base.World.clone_state` before each agent step of the game (its n
    agent steps x B) and the rewards of all its S steps (S, B)."""


class Uniforms(NamedTuple):
    """The uniforms of an imagined stretch: actions (n, B), agent and model spikes
    (steps, B, N) or None, and ``t0`` the index of the stretch's first step in the spikes'."""

    act: torch.Tensor
    agent: torch.Tensor | None = None
    model: torch.Tensor | None = None
    t0: int = 0


# ----------------------------------------------------------------------------- awake


@dataclass
class GameResult:
    """Per-realization numbers of one awake game, (B,) numpy each."""

    reward: np.ndarray
    model_xi_error: np.ndarray
    model_r_error: np.ndarray
    entropy: np.ndarray
    agent_rate: np.ndarray
    model_rate: np.ndarray
    steps: np.ndarray
    dream_env_steps: np.ndarray | None = None
    """Real env steps taken by this game's dreams (``dream_init=real``), not interactions."""
    dream_sim_steps: np.ndarray | None = None
    """Emulator steps taken by this game's ceiling dreams (:mod:`biodream.variants.ceiling`), not
    interactions."""
    carry: Carry = field(default_factory=Carry)
    """What the game hands to the dreams after it."""


class _GameStats:
    """Running sums of one awake game's numbers, masked to the realizations still playing."""

    def __init__(self, system: System):
        z = torch.zeros(system.B, dtype=system.dtype, device=system.device)
        self.sq_xi, self.sq_r, self.ent, self.a_spk, self.m_spk = (z.clone() for _ in range(5))
        self.reward, self.n_model, self.n_agent = (np.zeros(system.B) for _ in range(3))

    def add(self, tr: Transition, m: ModelStep, pi, agent: Agent, model: WorldModel) -> None:
        """One step; ``pi`` None while the agent does not act (start-up)."""
        if pi is not None:
            self.reward += tr.r_np * tr.live_np
            self.n_agent += tr.live_np
            self.ent -= (pi * torch.log(pi.clamp_min(1e-30))).sum(-1) * tr.live
            self.a_spk += agent.rate() * tr.live
        self.sq_xi += (m.eps_xi**2).mean(-1) * tr.live
        self.sq_r += m.eps_r**2 * tr.live
        self.m_spk += model.rate() * tr.live
        self.n_model += tr.live_np

    def result(self) -> GameResult:
        nm, na = np.maximum(self.n_model, 1), np.maximum(self.n_agent, 1)
        return GameResult(
            reward=self.reward,
            model_xi_error=np.sqrt(self.sq_xi.cpu().numpy() / nm),
            model_r_error=np.sqrt(self.sq_r.cpu().numpy() / nm),
            entropy=self.ent.cpu().numpy() / na,
            agent_rate=self.a_spk.cpu().numpy() / na,
            model_rate=self.m_spk.cpu().numpy() / nm,
            steps=self.n_agent,
        )


class _Planner:
    """The plans of one awake game (paper §Planning): plan j from agent step 2 n_fut (j + 1)."""

    def __init__(self, system: System, hooks: Variants, game: int, n_fut: int, rec: NullRecorder):
        self.system, self.hooks, self.game = system, hooks, game
        self.n_fut, self.every = n_fut, 2 * n_fut
        n_plans = (system.cfg.phases.T - 1) // self.every if n_fut else 0
        learn = n_plans and update_schedule(game, system.cfg).plan_pg
        self.ev = system.evidence(n_plans * n_fut, hooks.value_fn) if learn else None
        self.on = bool(n_plans) and (self.ev is not None or rec.active)
        self.t: list[int] = []
        self.xi: list[torch.Tensor] = []

    def at(self, t: int, k: int, xi: torch.Tensor) -> None:
        """Before step t (agent step k) of the game: plan from ξ if it is time."""
        if self.on and k > 0 and k % self.every == 0:
            self.t.append(t)
            self.xi.append(
                plan(
                    self.system, self.hooks, xi, self.ev, self.game, k // self.every - 1, self.n_fut
                )  # fmt: skip
            )

    def record(self, rec: NullRecorder) -> None:
        if self.t:
            rec.set("plan.t", np.array(self.t))
            rec.set("plan.xi", torch.stack(self.xi).cpu().numpy())


class _Kept:
    """What an awake game keeps for the dreams after it (:class:`Carry`): its inputs, and
    with them the worlds' states before each agent step and the rewards."""

    def __init__(self, wants: set[str]):
        self.inputs = "inputs" in wants or "states" in wants
        self.states = "states" in wants
        self.xi: list[torch.Tensor] = []
        self.a: list[torch.Tensor] = []
        self.clones: list[list] = []
        self.r: list[torch.Tensor] = []
        self.live: list[torch.Tensor] = []

    def before(self, worlds: list[World], k: int) -> None:
        if self.states and k >= 0:
            self.clones.append([w.clone_state() for w in worlds])

    def after(self, xi: torch.Tensor, tr: Transition) -> None:
        if self.inputs:
            self.xi.append(xi)
            self.a.append(tr.action)
            self.r.append(tr.r)
            self.live.append(tr.live)

    def carry(self, F, xi: torch.Tensor, steps: np.ndarray, game: int) -> Carry:
        inputs = None
        if self.inputs:
            inputs = GameInputs(
                torch.stack([*self.xi, xi]), torch.stack(self.a), steps.copy(),
                torch.stack(self.r), torch.stack(self.live), game,
            )  # fmt: skip
        states = (self.clones, torch.stack(self.r)) if self.states else None
        return Carry(F, inputs, states)


def awake(
    system: System, hooks: Variants, game: int, rec: NullRecorder | None = None
) -> GameResult:
    """One real game: T_startup NOOP frames (model only), then up to T agent steps (SPEC §6).

    The model learns every step (unless frozen); the agent accumulates evidence with the real
    reward, plus planning evidence when ``n_fut > 0``, and is updated at the end of the game.
    The result's ``carry`` holds what the dreams after the game need (:class:`Carry`).
    ``hooks``: the run's variants (:mod:`biodream.variants`).
    """
    cfg, ph = system.cfg, system.cfg.phases
    rec = NullRecorder() if rec is None else rec
    when = update_schedule(game, cfg)
    on, learn_awake, inherit = when.learning, when.awake_pg, when.inherit
    # a dream that inherits F (SPEC §6a.2) needs the game's traces even without awake PG
    wants = learn_awake or inherit or hooks.wants_evidence(on)
    ev = system.evidence(ph.T, hooks.value_fn) if wants else None
    planner = _Planner(system, hooks, game, when.n_fut, rec)
    kept = _Kept(hooks.keeps(on))
    xi, stats = _play(system, game, ev, planner, kept, rec)
    result = stats.result()
    F = ev.traces() if ev is not None and inherit else None
    result.carry = kept.carry(F, xi, result.steps, game)
    sources = [e for e in (ev if learn_awake else None, planner.ev) if e is not None]
    if sources:
        system.agent.update(*_sum_evidence(sources))
    elif when.empty_step and game >= 1:  # SPEC §6b.1: G = 0, still a step
        system.agent.update_on_nothing()
    hooks.after_game(system, ev, result, on)
    rec.frame(system.worlds[0])
    rec.final(system, xi)
    planner.record(rec)
    rec.weights(system, suffix=".end")
    return result


def _play(
    system: System,
    game: int,
    ev: PolicyEvidence | None,
    planner: _Planner,
    kept: _Kept,
    rec: NullRecorder,
) -> tuple[torch.Tensor, _GameStats]:
    """The steps of awake game ``game``; returns the last ξ and the game's sums."""
    ph, agent, model = system.cfg.phases, system.agent, system.model
    u_act = system.tensor(system.streams.uniform((ph.T,), game, AWAKE, ACTION)).T.contiguous()
    steps = ph.T_startup + ph.T
    u_as, u_ms = system.spike_uniforms(steps, game, AWAKE)
    xi = system.reset_worlds()
    agent.reset()
    model.reset()
    alive = np.ones(system.B, bool)
    noop = torch.zeros(system.B, dtype=torch.long, device=system.device)
    stats = _GameStats(system)
    rec.weights(system)
    for t in range(steps):
        k = t - ph.T_startup  # the agent acts from k = 0
        planner.at(t, k, xi)
        rec.frame(system.worlds[0])
        xi_in = system.xi_in(xi)
        a, pi = agent.act(xi_in, u_act[k], _u(u_as, t)) if k >= 0 else (noop, None)
        kept.before(system.worlds, k)
        tr = system.step_worlds(xi, a, alive, acting=k >= 0)
        kept.after(xi, tr)
        m = model.observe(tr, xi_in, system.delta_clip, _u(u_ms, t))
        if ev is not None and pi is not None:  # the agent acted
            agent.accumulate(ev, tr.action, pi, tr.r * tr.live)
        rec.step(system, xi, tr.action if k >= 0 else None, tr.r, pi, m.dxi_hat, m.r_hat, k >= 0)
        stats.add(tr, m, pi, agent, model)
        xi = tr.xi_next
        if not alive.any():
            break
    return xi, stats


def _sum_evidence(sources: list[PolicyEvidence]) -> tuple[torch.Tensor, torch.Tensor]:
    """(G_rec, G_out) summed over the game's evidence and its plans' evidence."""
    G_rec, G_out = sources[0].total()
    for more in sources[1:]:
        P_rec, P_out = more.total()
        G_rec, G_out = G_rec + P_rec, G_out + P_out
    return G_rec, G_out


# ----------------------------------------------------------------------------- imagination


class ModelWorld:
    """The paper's imagined world: ξ ← clip(ξ + Δξ̂) (or ξ + Δξ̂ without ``clip``), reward r̂.

    A dream source (:func:`imagine`'s ``source``): ``step`` gives the next ξ and the reward
    a step credits, ``counters`` the rules of which steps count that the source adds."""

    def __init__(self, system: System, clip: bool = True):
        self.lo, self.hi = system.xi_range.clip()
        self.clip = clip

    def counters(self) -> list:
        return []

    def step(self, xi, a, dxi_hat, r_hat) -> tuple[torch.Tensor, torch.Tensor]:
        if self.clip:
            return torch.minimum(torch.maximum(xi + dxi_hat, self.lo), self.hi), r_hat
        return xi + dxi_hat, r_hat


def _reset_e(system: System) -> None:
    """e ← 0 in both networks (``phases.dream_reset_eligibility``, SPEC §6a.3)."""
    for mod in (system.agent, system.model):
        mod.state = mod.state._replace(e=torch.zeros_like(mod.state.e))


def imagine(system, hooks: Variants, xi, ev, u: Uniforms, rec=None, dreaming=False, source=None):
    """n steps in the model's world, n the rows of ``u.act`` (shared by dreams and planning):
    the agent acts on ξ, the source moves ξ and gives the reward r (default
    :class:`ModelWorld`), evidence with the credited r (hook ``credit`` of ``hooks``, the run's
    variants). ``dreaming``: the dream options (clip, e reset) and the variants' rules of which
    steps count apply. Returns the trajectory (B, n+1, D) and Σ r."""
    rec = NullRecorder() if rec is None else rec
    ph, agent, n = system.cfg.phases, system.agent, len(u.act)
    src = ModelWorld(system, ph.dream_clip or not dreaming) if source is None else source
    rules = (hooks.counters(system) if dreaming else []) + src.counters()
    live = torch.ones(system.B, dtype=torch.bool, device=system.device) if rules else None
    ret = torch.zeros(system.B, dtype=system.dtype, device=system.device)
    traj = [xi]
    for k in range(n):
        if live is not None:  # there are rules: each narrows the live realizations
            for rule in rules:
                live = rule(xi, live)
        if dreaming and ph.dream_reset_eligibility:
            _reset_e(system)
        xi_in = system.xi_in(xi)
        a, pi = agent.act(xi_in, u.act[k], _u(u.agent, u.t0 + k))
        dxi_hat, r_hat = system.model.predict(a, xi_in, _u(u.model, u.t0 + k))
        xi_next, r = src.step(xi, a, dxi_hat, r_hat)
        r_live = r if live is None else torch.where(live, r, torch.zeros_like(r))
        if ev is not None:
            agent.accumulate(ev, a, pi, hooks.credit(r, r_live, live), live)
        rec.step(system, xi, a, r, pi, dxi_hat, r_hat, True)
        xi = xi_next
        ret += r_live
        traj.append(xi)
    return torch.stack(traj, dim=1), ret


def plan(
    system: System,
    hooks: Variants,
    xi: torch.Tensor,
    ev: PolicyEvidence | None,
    game: int,
    j: int,
    n_fut: int,
) -> torch.Tensor:
    """Plan j of this game: save both networks' state, imagine n_fut steps from the real ξ,
    restore the state (paper §Planning). Evidence goes to ``ev`` in its own trace."""
    saved = (system.agent.snapshot(), system.model.snapshot())
    u_act = system.tensor(system.streams.uniform((n_fut,), game, PLAN, j, ACTION)).T.contiguous()
    u_as, u_ms = system.spike_uniforms(n_fut, game, PLAN, j)
    if ev is not None:
        ev.begin()
    traj, _ = imagine(system, hooks, xi, ev, Uniforms(u_act, u_as, u_ms))
    system.agent.restore(saved[0])
    system.model.restore(saved[1])
    return traj


def _real_start(system: System, u_ms, rec: NullRecorder) -> tuple[torch.Tensor, np.ndarray]:
    """The authors' dream start (SPEC §6a.1): reset every real env, step it ``dream_noops``
    times with NOOP unseen (0 in their code), then T_warmup + 1 times with NOOP; the model
    steps on (NOOP, ξ) of the first T_warmup of those states (no learning), the agent is not
    stepped. Returns ξ_0 (the last state) and the env steps (B,)."""
    ph = system.cfg.phases
    n, B, D = ph.T_warmup, system.B, system.spec.dim
    states = np.empty((n + 1, B, D))
    env_steps = np.zeros(B)
    x = np.stack([w.reset() for w in system.worlds])
    running = np.ones(B, bool)
    for t in range(-ph.dream_noops, n + 1):
        run = np.flatnonzero(running)  # an episode that ends in the warm-up keeps its state
        ws = [system.worlds[b] for b in run]
        for b, (xb, _, done) in zip(run, step_all(ws, [0] * run.size), strict=True):
            x[b], running[b] = xb, not done
        env_steps[run] += 1
        if t >= 0:
            states[t] = x
    noop = torch.zeros(B, dtype=torch.long, device=system.device)
    zero = torch.zeros(B, dtype=system.dtype, device=system.device)
    for t in range(n):
        xi = system.tensor(states[t])
        dxi_hat, r_hat = system.model.predict(noop, system.xi_in(xi), _u(u_ms, t))
        rec.step(system, xi, None, zero, None, dxi_hat, r_hat, False)
    return system.tensor(states[n]), env_steps


def _imagined_start(
    system: System, game: int, k: int, u_as, u_ms, rec: NullRecorder
) -> torch.Tensor:
    """ξ_0 drawn uniformly in the range observed awake (``random``) or the last game's ξ_0
    (``start``); both networks warm up T_warmup NOOP steps on ξ_0 without learning."""
    ph = system.cfg.phases
    if ph.dream_init == "start":
        xi0 = system.xi_range.start.clone()
    else:
        u = system.tensor(system.streams.uniform((system.spec.dim,), game, DREAM, k, XI0))
        xi0 = system.xi_range.draw(u)
    noop = torch.zeros(system.B, dtype=torch.long, device=system.device)
    xi_in0 = system.xi_in(xi0)
    zero = torch.zeros(system.B, dtype=system.dtype, device=system.device)
    for t in range(ph.T_warmup):
        system.agent.step(xi_in0, _u(u_as, t))
        system.agent.pi = system.agent.policy()
        dxi_hat, r_hat = system.model.predict(noop, xi_in0, _u(u_ms, t))
        rec.step(system, xi0, None, zero, system.agent.pi, dxi_hat, r_hat, True)
    return xi0


class Dreamt(NamedTuple):
    """What a dream gives back: Σ r̂ (B,), the real env steps its start took (B,), and the
    traces F the next dream inherits (the carry's, unless this dream inherited them)."""

    ret: np.ndarray
    env_steps: np.ndarray
    F: tuple[torch.Tensor, torch.Tensor] | None


def dream(
    system: System,
    hooks: Variants,
    game: int,
    k: int,
    rec: NullRecorder | None = None,
    learning: bool | None = None,
    carry: Carry | None = None,
) -> Dreamt:
    """Dream k after game ``game``: a start (``phases.dream_init``) with T_warmup warm-up steps
    without learning, then T_dream imagined steps; update the agent at the end (SPEC §6, §6a).
    ``learning`` false (a game before start_learn): no evidence, and the update on G = 0 that
    ``agent.update_every_episode`` asks for (SPEC §6b.1); None: as :func:`update_schedule`
    says for ``game``. ``carry``: what the game (or the
    dream before) handed on, the traces F a dream inherits (``phases.dream_reset_traces``
    false; None: F from 0). ``hooks``: the run's variants."""
    cfg, ph = system.cfg, system.cfg.phases
    rec = NullRecorder() if rec is None else rec
    system.agent.reset()
    system.model.reset()
    steps = ph.T_warmup + ph.T_dream
    u_as, u_ms = system.spike_uniforms(steps, game, DREAM, k)
    u_act = system.tensor(
        system.streams.uniform((ph.T_dream,), game, DREAM, k, ACTION)
    ).T.contiguous()
    rec.weights(system)
    if ph.dream_init == "real":
        xi0, env_steps = _real_start(system, u_ms, rec)
    else:
        xi0, env_steps = _imagined_start(system, game, k, u_as, u_ms, rec), np.zeros(system.B)
    when = update_schedule(game, cfg)
    if learning is not None:  # a caller's own choice (a dream after the last game)
        when = when._replace(dream_pg=learning and cfg.agent.learn_dream)
    ev = system.evidence(ph.T_dream, hooks.value_fn) if when.dream_pg else None
    inherit = ev is not None and not ph.dream_reset_traces
    F0 = None if carry is None else carry.F
    if ev is not None and inherit and F0 is not None:
        ev.carry_in(*F0)
    u = Uniforms(u_act, u_as, u_ms, ph.T_warmup)
    traj, ret = imagine(system, hooks, xi0, ev, u, rec, dreaming=True)
    F = F0 if ev is None else _dream_update(system, hooks, ev, F0)
    if ev is None and when.empty_step:
        system.agent.update_on_nothing(mask=hooks.dream_mask(), opt=hooks.optimizer(dream=True))
    rec.final(system, traj[:, -1])
    rec.weights(system, suffix=".end")
    return Dreamt(ret.cpu().numpy(), env_steps, F)


def _dream_update(system: System, hooks: Variants, ev: PolicyEvidence, F0):
    """A dream's agent update where the hook ``dream_mask`` lets it; returns the traces F the
    next dream inherits: the dream's where it inherited ``F0`` (``F0`` kept where the update
    is masked off), else ``F0``."""
    mask = hooks.dream_mask()
    F = F0
    if not system.cfg.phases.dream_reset_traces:
        F = ev.traces()
        if mask is not None and F0 is not None:  # gated off: F stays
            m = mask.view(-1, 1, 1)
            F = (torch.where(m, F[0], F0[0]), torch.where(m, F[1], F0[1]))
    system.agent.update(*ev.total(), mask=mask, opt=hooks.optimizer(dream=True))
    return F

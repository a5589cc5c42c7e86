"""The paper's verbs: ``awake`` (a real game), ``dream`` (the model replaces the world) and
``plan`` (short imagined futures inside an awake game), over B realizations at once (SPEC §6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from .config import Config, ConfigError
from .inputs import InputCode, n_inputs
from .networks import Agent, ModelStep, Transition, WorldModel
from .plasticity import PolicyEvidence, reward_baseline
from .recording import NullRecorder
from .worlds.base import IN_PLAY, World, WorldSpec, step_all

# Stream purposes: every random draw is keyed (seed, realization, game, purpose, k).
INIT, WORLD, AWAKE, DREAM, PLAN, BRANCH = 0, 1, 2, 3, 4, 5
ACTION, AGENT_SPIKES, MODEL_SPIKES, XI0 = 0, 1, 2, 3
SHARED = 2**32 - 1
"""The realization index of draws shared by all realizations (``inputs.shared_W_in``)."""


class Streams:
    """Counter-based random streams: one numpy generator per (seed, realization, key...).

    A realization's draws depend only on its own index, never on the batch it runs in.
    """

    def __init__(self, seed: int, realizations: list[int]):
        self.seed, self.realizations = seed, realizations

    def rngs(self, *key: int) -> list[np.random.Generator]:
        return [
            np.random.default_rng(np.random.SeedSequence([self.seed, r, *key]))
            for r in self.realizations
        ]

    def uniform(self, shape: tuple[int, ...], *key: int) -> np.ndarray:
        """(B, *shape) uniforms in [0, 1)."""
        return np.stack([g.random(shape) for g in self.rngs(*key)])

    def world_seed(self, b: int) -> int:
        ss = np.random.SeedSequence([self.seed, self.realizations[b], WORLD])
        return int(ss.generate_state(1)[0])


@dataclass
class System:
    """B realizations of the two-module network and their worlds, advancing together."""

    cfg: Config
    spec: WorldSpec
    worlds: list[World]
    agent: Agent
    model: WorldModel
    streams: Streams
    device: torch.device
    dtype: torch.dtype
    interactions: np.ndarray  # (B,) agent steps in the real world
    xi_min: torch.Tensor  # (B, D) range of ξ observed awake
    xi_max: torch.Tensor
    xi_start: torch.Tensor  # (B, D) ξ_0 of the last awake game
    F_carry: tuple[torch.Tensor, torch.Tensor] | None = None  # traces F a dream inherits
    game_inputs: tuple[torch.Tensor, torch.Tensor, np.ndarray] | None = None
    """``phases.dream_branch``: the last game's ξ (S+1, B, D), actions (S, B), agent steps (B,)."""
    game_states: tuple[list[list], torch.Tensor] | None = None
    """``phases.branch_dynamics=emulator`` or ``branch_reward=emulator`` (issue 25): the worlds'
    :meth:`~biodream.worlds.base.World.clone_state` before each agent step of the last game
    (its n agent steps x B) and the rewards of all its S steps (S, B)."""
    exact_world: bool = True
    """False once a resumed world could not be restored and restarted from its seed."""

    @classmethod
    def build(cls, cfg: Config, spec: WorldSpec, worlds: list[World]) -> System:
        device, dtype = torch.device(cfg.device), getattr(torch, cfg.dtype)
        B = cfg.realizations
        streams = Streams(cfg.seed, [cfg.realization_offset + b for b in range(B)])
        D, K = spec.dim, spec.n_actions
        n_in = n_inputs(D, cfg.inputs.code, cfg.inputs.units)
        shared = Streams(cfg.seed, [SHARED] * B) if cfg.inputs.shared_W_in else None
        agent = Agent(cfg.agent, cfg.adam, n_in, K, streams.rngs(INIT, 0), device, dtype,
                      in_rngs=shared.rngs(INIT, 0) if shared else None)  # fmt: skip
        model = WorldModel(
            cfg.model, cfg.adam, D, K, streams.rngs(INIT, 1), device, dtype, n_in=n_in,
            in_rngs=shared.rngs(INIT, 1) if shared else None,
        )  # fmt: skip
        big = torch.full((B, D), float("inf"), dtype=dtype, device=device)
        return cls(
            cfg,
            spec,
            worlds,
            agent,
            model,
            streams,
            device,
            dtype,
            interactions=np.zeros(B, np.int64),
            xi_min=big.clone(),
            xi_max=-big,
            xi_start=torch.zeros(B, D, dtype=dtype, device=device),
        )

    # -- small helpers -------------------------------------------------------------
    @property
    def B(self) -> int:
        return self.cfg.realizations

    def tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), dtype=self.dtype).to(self.device)

    def xi_in(self, xi: torch.Tensor) -> torch.Tensor:
        """What the networks read of ξ: ξ_in = (ξ - offset) / scale, about [0, 1], or its
        population code (``inputs.code``, :mod:`biodream.inputs`)."""
        return self.input_code(xi)

    def __post_init__(self):
        c = self.cfg.inputs
        offset, scale = self.tensor(self.spec.xi_offset), self.tensor(self.spec.xi_scale)
        self.input_code = InputCode.from_config(offset, scale, c)
        self.delta_clip = (
            self.cfg.model.delta_clip
            if self.cfg.model.delta_clip is not None
            else self.spec.delta_clip
        )
        ph, z = self.cfg.phases, torch.zeros(self.B, dtype=self.dtype, device=self.device)
        self.r_base, self.r_var = z.clone(), z + 1.0  # phases.dream_baseline: b, σ²
        self.gate_errors = np.zeros((self.B, 0))  # phases.dream_gate: model_xi_error per game
        self.gate_open = np.ones(self.B, bool)
        self.in_play = IN_PLAY.get(self.spec.name) if ph.dream_stop_out_of_play else None
        if ph.dream_stop_out_of_play and self.in_play is None:
            raise ConfigError(
                f"phases.dream_stop_out_of_play: no ball-in-play test for world "
                f"{self.spec.name!r} (known: {', '.join(IN_PLAY)})"
            )

    def extra_tensors(self) -> dict[str, torch.Tensor]:
        """The state of the issue-15 options that a checkpoint must carry (none when off)."""
        ph, t = self.cfg.phases, {}
        if ph.dream_baseline is not None:
            t["dream.baseline"], t["dream.baseline_var"] = self.r_base, self.r_var
        if ph.dream_gate:
            t["dream.gate_errors"] = torch.as_tensor(self.gate_errors.copy())
        return t

    def load_extra_tensors(self, t: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`extra_tensors` saved (a missing entry raises KeyError)."""
        ph = self.cfg.phases
        if ph.dream_baseline is not None:
            self.r_base.copy_(t["dream.baseline"])
            self.r_var.copy_(t["dream.baseline_var"])
        if ph.dream_gate:
            self.gate_errors = t["dream.gate_errors"].double().numpy().copy()
            self._update_gate()

    def note_game(self, res: GameResult) -> None:
        """After an awake game: keep its model error for ``phases.dream_gate``."""
        if self.cfg.phases.dream_gate:
            self.gate_errors = np.concatenate([self.gate_errors, res.model_xi_error[:, None]], 1)
            self._update_gate()

    def _update_gate(self) -> None:
        """gate open ⇔ m_g < median(m_0..m_g), m_g the mean model_xi_error of games g-9..g."""
        e = self.gate_errors
        if e.shape[1] == 0:
            self.gate_open = np.ones(self.B, bool)
            return
        c = np.cumsum(e, axis=1)
        n = np.arange(1, e.shape[1] + 1)
        lag = np.concatenate([np.zeros((self.B, GATE_GAMES)), c], 1)[:, : e.shape[1]]
        means = (c - lag) / np.minimum(n, GATE_GAMES)
        self.gate_open = means[:, -1] < np.median(means, axis=1)

    def dream_mask(self) -> torch.Tensor | None:
        """Where a dream may update the agent (``phases.dream_gate``), (B,) bool; None: all."""
        if not self.cfg.phases.dream_gate:
            return None
        return torch.as_tensor(self.gate_open, device=self.device)

    def clip_range(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Where dreamed ξ is kept: the world's valid range, else the range observed awake."""
        if self.spec.xi_low is not None:
            return self.tensor(self.spec.xi_low).expand(self.B, -1), self.tensor(
                self.spec.xi_high
            ).expand(self.B, -1)
        return self.xi_min, self.xi_max

    def spike_uniforms(self, steps: int, *key: int) -> tuple[torch.Tensor | None, ...]:
        """Per-step uniforms (steps, B, N) for stochastic agent and model spikes, else None."""
        out: list[torch.Tensor | None] = []
        for purpose, c in ((AGENT_SPIKES, self.cfg.agent), (MODEL_SPIKES, self.cfg.model)):
            if c.stochastic:
                u = self.streams.uniform((steps, c.N), *key, purpose)
                out.append(self.tensor(u).transpose(0, 1).contiguous())
            else:
                out.append(None)
        return tuple(out)

    def evidence(self, capacity: int) -> PolicyEvidence:
        a = self.cfg.agent
        return PolicyEvidence(
            self.B,
            a.N,
            self.spec.n_actions,
            max(capacity, 1),
            a.lam,
            self.cfg.agent_fast,
            self.device,
            self.dtype,
            critic=a.critic,
        )

    def reset_worlds(self) -> torch.Tensor:
        """Start a real game: every world reset (then ``phases.reset_noops`` NOOP steps in
        all, counting the world's own), ξ_0 (B, D) kept as ``xi_start``."""
        x = np.stack([w.reset() for w in self.worlds])
        n = self.cfg.phases.reset_noops
        for _ in range(0 if n is None else n - getattr(self.worlds[0], "reset_noops", 0)):
            x = np.stack([xb for xb, _, _ in step_all(self.worlds, [0] * self.B)])
        xi = self.tensor(x)
        self.xi_start = xi.clone()
        return xi

    def step_worlds(
        self, xi: torch.Tensor, a: torch.Tensor, alive: np.ndarray, acting: bool
    ) -> Transition:
        """One real step of every world whose episode runs (``alive``, updated in place), the
        others hold ξ and take NOOP. Keeps the range of ξ observed awake; when the agent
        ``acting``, counts its interactions. The model learns where the episode ran and,
        with ``model.freeze_after`` = K, while the interactions so far are < K."""
        live_np = alive.copy()
        live = torch.as_tensor(live_np, device=self.device)
        a = torch.where(live, a, torch.zeros_like(a))
        a_np = a.cpu().numpy()
        nxt, r_np = xi.cpu().numpy().astype(np.float64), np.zeros(self.B)
        run = np.flatnonzero(live_np)
        for b, (x, r, done) in zip(
            run, step_all([self.worlds[b] for b in run], a_np[run].tolist()), strict=True
        ):
            nxt[b], r_np[b], alive[b] = x, r, not done
        self.xi_min = torch.minimum(self.xi_min, torch.where(live[:, None], xi, self.xi_min))
        self.xi_max = torch.maximum(self.xi_max, torch.where(live[:, None], xi, self.xi_max))
        learn, frozen = live.clone(), self.cfg.model.freeze_after
        if frozen is not None:
            learn &= torch.as_tensor(self.interactions < frozen, device=self.device)
        if acting:
            self.interactions += live_np.astype(np.int64)
        return Transition(xi, a, self.tensor(nxt), self.tensor(r_np), live, learn, r_np, live_np)


GATE_GAMES = 10
"""``phases.dream_gate``: games in the model's recent awake error."""


def _u(u: torch.Tensor | None, t: int) -> torch.Tensor | None:
    return None if u is None else u[t]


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
    """Emulator steps taken by this game's ceiling dreams (issue 25), not interactions."""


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


def awake(system: System, game: int, rec: NullRecorder | None = None) -> GameResult:
    """One real game: T_startup NOOP frames (model only), then up to T agent steps (SPEC §6).

    The model learns every step (unless frozen); the agent accumulates evidence with the real
    reward, plus planning evidence when ``n_fut > 0``, and is updated at the end of the game.
    """
    cfg, ph = system.cfg, system.cfg.phases
    agent, model = system.agent, system.model
    rec = NullRecorder() if rec is None else rec
    agent_on = game >= cfg.agent.start_learn
    learn_awake = agent_on and cfg.agent.learn_awake
    n_fut = ph.n_fut if agent_on else 0
    # a dream that inherits F (SPEC §6a.2) needs the game's traces even without awake PG
    carry = agent_on and cfg.agent.learn_dream and ph.n_dreams > 0 and not ph.dream_reset_traces
    every = 2 * n_fut
    n_plans = (ph.T - 1) // every if n_fut else 0
    critic = cfg.agent.critic  # V learns from every real game, from game 0
    replay = ph.replay_updates if agent_on else 0  # the equal-update control (issue 15 b)
    ev = system.evidence(ph.T) if learn_awake or carry or critic or replay else None
    plan_ev = system.evidence(n_plans * n_fut) if n_plans and cfg.agent.learn_dream else None
    planning = n_plans and (plan_ev is not None or rec.active)
    u_act = system.tensor(system.streams.uniform((ph.T,), game, AWAKE, ACTION)).T.contiguous()
    steps = ph.T_startup + ph.T
    u_as, u_ms = system.spike_uniforms(steps, game, AWAKE)

    xi = system.reset_worlds()
    agent.reset()
    model.reset()
    alive = np.ones(system.B, bool)
    noop = torch.zeros(system.B, dtype=torch.long, device=system.device)
    stats = _GameStats(system)
    plan_t, plan_xi = [], []
    keep = ph.dream_branch > 0 and agent_on  # the inputs that branched dreams replay
    seen_xi, seen_a = [], []
    clone = keep and (ph.branch_dynamics == "emulator" or ph.branch_reward == "emulator")
    seen_states, seen_r = [], []  # issue 25: where ceiling dreams branch from
    rec.weights(system)

    for t in range(steps):
        k = t - ph.T_startup  # the agent acts from k = 0
        if planning and k > 0 and k % every == 0:
            plan_t.append(t)
            plan_xi.append(plan(system, xi, plan_ev, game, k // every - 1, n_fut))
        rec.frame(system.worlds[0])
        xi_in = system.xi_in(xi)
        a, pi = agent.act(xi_in, u_act[k], _u(u_as, t)) if k >= 0 else (noop, None)
        if clone and k >= 0:
            seen_states.append([w.clone_state() for w in system.worlds])
        tr = system.step_worlds(xi, a, alive, acting=k >= 0)
        if clone:
            seen_r.append(tr.r)
        if keep:
            seen_xi.append(xi)
            seen_a.append(tr.action)
        m = model.observe(tr, xi_in, system.delta_clip, _u(u_ms, t))
        if ev is not None and pi is not None:  # the agent acted
            agent.accumulate(ev, tr.action, pi, tr.r * tr.live)
        rec.step(system, xi, tr.action if k >= 0 else None, tr.r, pi, m.dxi_hat, m.r_hat, k >= 0)
        stats.add(tr, m, pi, agent, model)
        xi = tr.xi_next
        if not alive.any():
            break

    system.F_carry = ev.traces() if ev is not None and carry else None
    result = stats.result()
    if keep:
        seen_xi.append(xi)
        system.game_inputs = (torch.stack(seen_xi), torch.stack(seen_a), result.steps.copy())
    system.game_states = (seen_states, torch.stack(seen_r)) if clone else None
    sources = [e for e in (ev if learn_awake else None, plan_ev) if e is not None]
    if sources:
        agent.update(*_sum_evidence(sources))
    elif cfg.agent.update_every_episode and game >= 1:  # SPEC §6b.1: G = 0, still a step
        agent.update_on_nothing()
    if replay and ev is not None:
        G = ev.total()
        for _ in range(replay):  # the real game's evidence again, as a dream's update would be
            agent.update(*G, dream=True)
    if critic and ev is not None:
        agent.learn_value(ev)
    rec.frame(system.worlds[0])
    rec.final(system, xi)
    if plan_t:
        rec.set("plan.t", np.array(plan_t))
        rec.set("plan.xi", torch.stack(plan_xi).cpu().numpy())
    rec.weights(system, suffix=".end")
    system.note_game(result)
    return result


def _sum_evidence(sources: list[PolicyEvidence]) -> tuple[torch.Tensor, torch.Tensor]:
    """(G_rec, G_out) summed over the game's evidence and its plans' evidence."""
    G_rec, G_out = sources[0].total()
    for more in sources[1:]:
        P_rec, P_out = more.total()
        G_rec, G_out = G_rec + P_rec, G_out + P_out
    return G_rec, G_out


# ----------------------------------------------------------------------------- imagination


def imagine(
    system: System,
    xi: torch.Tensor,
    n: int,
    ev: PolicyEvidence | None,
    u_act,
    u_as=None,
    u_ms=None,
    rec: NullRecorder | None = None,
    t0: int = 0,
    clip: bool = True,
    reset_e: bool = False,
    stop: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n steps in the model's world: the agent acts on ξ, ξ ← clip(ξ + Δξ̂) (or ξ + Δξ̂
    without ``clip``), evidence with r̂; ``reset_e``: e ← 0 in both networks before each step.
    With ``phases.dream_baseline`` the evidence gets r̂ - b (:func:`reward_baseline`).
    ``stop``: from the step where a realization's ball, having been in play, is out of play,
    its steps add no evidence and no r̂ to Σ r̂ (``phases.dream_stop_out_of_play``).

    Shared by dreams and planning. Returns the trajectory (B, n+1, D) and Σ r̂ (B,).
    """
    rec = NullRecorder() if rec is None else rec
    ph = system.cfg.phases
    lo, hi = system.clip_range()
    traj = [xi]
    ret = torch.zeros(system.B, dtype=system.dtype, device=system.device)
    live = seen = None
    if stop and system.in_play is not None:
        live = torch.ones(system.B, dtype=torch.bool, device=system.device)
        seen = torch.zeros_like(live)
    for k in range(n):
        if live is not None and seen is not None:
            in_play = system.in_play(xi)
            seen = seen | in_play
            live = live & (in_play | ~seen)
        if reset_e:
            for mod in (system.agent, system.model):
                mod.state = mod.state._replace(e=torch.zeros_like(mod.state.e))
        xi_in = system.xi_in(xi)
        a, pi = system.agent.act(xi_in, u_act[k], _u(u_as, t0 + k))
        dxi_hat, r_hat = system.model.predict(a, xi_in, _u(u_ms, t0 + k))
        r_live = r_hat if live is None else torch.where(live, r_hat, torch.zeros_like(r_hat))
        if ev is not None:
            r_ev = r_live
            if ph.dream_baseline is not None:
                r_ev, system.r_base, system.r_var = reward_baseline(
                    r_hat, system.r_base, system.r_var, ph.dream_baseline,
                    ph.dream_baseline_scale, live,
                )  # fmt: skip
            system.agent.accumulate(ev, a, pi, r_ev, live)
        rec.step(system, xi, a, r_hat, pi, dxi_hat, r_hat, True)
        xi = torch.minimum(torch.maximum(xi + dxi_hat, lo), hi) if clip else xi + dxi_hat
        ret += r_live
        traj.append(xi)
    return torch.stack(traj, dim=1), ret


def plan(
    system: System, xi: torch.Tensor, ev: PolicyEvidence | None, game: int, j: int, n_fut: int
) -> torch.Tensor:
    """Plan j of this game: save both networks' state, imagine n_fut steps from the real ξ,
    restore the state (paper §Planning). Evidence goes to ``ev`` in its own trace."""
    saved = (system.agent.snapshot(), system.model.snapshot())
    u_act = system.tensor(system.streams.uniform((n_fut,), game, PLAN, j, ACTION)).T.contiguous()
    u_as, u_ms = system.spike_uniforms(n_fut, game, PLAN, j)
    if ev is not None:
        ev.begin()
    traj, _ = imagine(system, xi, n_fut, ev, u_act, u_as, u_ms)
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
        xi0 = system.xi_start.clone()
    else:
        u = system.tensor(system.streams.uniform((system.spec.dim,), game, DREAM, k, XI0))
        xi0 = system.xi_min + u * (system.xi_max - system.xi_min)
    noop = torch.zeros(system.B, dtype=torch.long, device=system.device)
    xi_in0 = system.xi_in(xi0)
    zero = torch.zeros(system.B, dtype=system.dtype, device=system.device)
    for t in range(ph.T_warmup):
        system.agent.step(xi_in0, _u(u_as, t))
        system.agent.pi = system.agent.policy()
        dxi_hat, r_hat = system.model.predict(noop, xi_in0, _u(u_ms, t))
        rec.step(system, xi0, None, zero, system.agent.pi, dxi_hat, r_hat, True)
    return xi0


def dream(
    system: System, game: int, k: int, rec: NullRecorder | None = None, learning: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Dream k after game ``game``: a start (``phases.dream_init``) with T_warmup warm-up steps
    without learning, then T_dream imagined steps; update the agent at the end (SPEC §6, §6a).
    ``learning`` false (a game before start_learn): no evidence, and the update on G = 0 that
    ``agent.update_every_episode`` asks for (SPEC §6b.1).
    Returns the dream's Σ r̂ (B,) and the real env steps its start took (B,)."""
    cfg, ph = system.cfg, system.cfg.phases
    agent, model = system.agent, system.model
    rec = NullRecorder() if rec is None else rec
    agent.reset()
    model.reset()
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
    ev = system.evidence(ph.T_dream) if cfg.agent.learn_dream and learning else None
    inherit = ev is not None and not ph.dream_reset_traces
    if ev is not None and inherit and system.F_carry is not None:
        ev.carry_in(*system.F_carry)
    traj, ret = imagine(
        system,
        xi0,
        ph.T_dream,
        ev,
        u_act,
        u_as,
        u_ms,
        rec,
        t0=ph.T_warmup,
        clip=ph.dream_clip,
        reset_e=ph.dream_reset_eligibility,
        stop=ph.dream_stop_out_of_play,
    )
    if ev is not None:
        mask = system.dream_mask()
        if inherit:
            F = ev.traces()
            if mask is not None and system.F_carry is not None:  # gated off: F stays
                m, F0 = mask.view(-1, 1, 1), system.F_carry
                F = (torch.where(m, F[0], F0[0]), torch.where(m, F[1], F0[1]))
            system.F_carry = F
        agent.update(*ev.total(), mask=mask, dream=True)
    elif cfg.agent.update_every_episode:
        agent.update_on_nothing(mask=system.dream_mask(), dream=True)
    rec.final(system, traj[:, -1])
    rec.weights(system, suffix=".end")
    return ret.cpu().numpy(), env_steps


def _shifted(u: torch.Tensor | None, shift: torch.Tensor) -> torch.Tensor | None:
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
    t0: int
    """Steps of the warm-up (max L): the index of the dream's first step in the uniforms."""
    u_act: torch.Tensor
    u_as: torch.Tensor | None
    u_ms: torch.Tensor | None


def branch_start(system: System, game: int, k: int) -> BranchStart:
    """The start of branched dream k after game ``game``: per realization, a start j ~
    U{0..n-1} over the game's n agent steps (keyed stream); both networks (reset) replay the
    game's real inputs before it without learning: the model steps on (a_t, ξ_t) for the
    T_startup + j real steps, the agent on ξ_t for its j steps. Realizations start their
    replay late by the difference of lengths, so that all branch points align."""
    ph = system.cfg.phases
    agent, model = system.agent, system.model
    if system.game_inputs is None:
        raise RuntimeError("branch: the game's inputs were not kept (phases.dream_branch = 0?)")
    xs, acts, n_agent = system.game_inputs
    rows = torch.arange(system.B, device=system.device)
    u = system.streams.uniform((), game, BRANCH, k, XI0)
    j = np.minimum((u * n_agent).astype(np.int64), np.maximum(n_agent - 1, 0).astype(np.int64))
    L = torch.as_tensor(ph.T_startup + j, device=system.device)  # real steps replayed
    L = L.clamp(max=xs.shape[0] - 1)
    n = int(L.max())
    shift = n - L  # realization b idles for the first shift_b steps
    steps = n + ph.T_branch
    u_as, u_ms = (_shifted(x, shift) for x in system.spike_uniforms(steps, game, BRANCH, k))
    u_act = system.tensor(
        system.streams.uniform((ph.T_branch,), game, BRANCH, k, ACTION)
    ).T.contiguous()
    agent.reset()
    model.reset()
    for i in range(n):
        t = i - shift  # each realization's own real step
        idx = t.clamp(min=0)
        xi_in = system.xi_in(xs[idx, rows])
        old = agent.state
        agent.step(xi_in, _u(u_as, i))
        _masked(agent, old, t >= ph.T_startup)  # the agent did not step in the start-up
        old = model.state
        model.predict(acts[idx, rows], xi_in, _u(u_ms, i))
        _masked(model, old, t >= 0)
    return BranchStart(xs[L, rows], j, L, n, u_act, u_as, u_ms)


def branch(system: System, game: int, k: int) -> np.ndarray:
    """Branched dream k after game ``game`` (``phases.dream_branch``, issue 15; MBPO-like):
    the start of :func:`branch_start`, then T_branch imagined steps from the real ξ of agent
    step j (as a dream: e reset, clip and stop as the dream options say), F from 0, and an
    agent update. Returns Σ r̂ (B,)."""
    cfg, ph = system.cfg, system.cfg.phases
    st = branch_start(system, game, k)
    ev = system.evidence(ph.T_branch) if cfg.agent.learn_dream else None
    _, ret = imagine(
        system,
        st.xi,
        ph.T_branch,
        ev,
        st.u_act,
        st.u_as,
        st.u_ms,
        t0=st.t0,
        clip=ph.dream_clip,
        reset_e=ph.dream_reset_eligibility,
        stop=ph.dream_stop_out_of_play,
    )
    if ev is not None:
        system.agent.update(*ev.total(), mask=system.dream_mask(), dream=True)
    return ret.cpu().numpy()

"""The paper's verbs: ``awake`` (a real game), ``dream`` (the model replaces the world) and
``plan`` (short imagined futures inside an awake game), over B realizations at once (SPEC §6).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .config import Config
from .networks import Agent, WorldModel
from .plasticity import PolicyEvidence, model_targets, policy_factors
from .worlds.base import World, WorldSpec

# Stream purposes: every random draw is keyed (seed, realization, game, purpose, k).
INIT, WORLD, AWAKE, DREAM, PLAN = 0, 1, 2, 3, 4
ACTION, AGENT_SPIKES, MODEL_SPIKES, XI0 = 0, 1, 2, 3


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
    interactions: np.ndarray = field(default=None)  # (B,) agent steps in the real world
    xi_min: torch.Tensor = field(default=None)  # (B, D) range of ξ observed awake
    xi_max: torch.Tensor = field(default=None)
    xi_start: torch.Tensor = field(default=None)  # (B, D) ξ_0 of the last awake game

    @classmethod
    def build(cls, cfg: Config, spec: WorldSpec, worlds: list[World]) -> System:
        device, dtype = torch.device(cfg.device), getattr(torch, cfg.dtype)
        B = cfg.realizations
        streams = Streams(cfg.seed, [cfg.realization_offset + b for b in range(B)])
        D, K = spec.dim, spec.n_actions
        agent = Agent(cfg.agent, cfg.adam, D, K, streams.rngs(INIT, 0), device, dtype)
        model = WorldModel(cfg.model, cfg.adam, D, K, streams.rngs(INIT, 1), device, dtype)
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
        """ξ_in = (ξ - offset) / scale, about [0, 1]: what the networks read."""
        return (xi - self._offset) / self._scale

    def __post_init__(self):
        self._offset = self.tensor(self.spec.xi_offset)
        self._scale = self.tensor(self.spec.xi_scale)
        self.delta_clip = (
            self.cfg.model.delta_clip
            if self.cfg.model.delta_clip is not None
            else self.spec.delta_clip
        )

    def clip_range(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Where dreamed ξ is kept: the world's valid range, else the range observed awake."""
        if self.spec.xi_low is not None:
            return self.tensor(self.spec.xi_low).expand(self.B, -1), self.tensor(
                self.spec.xi_high
            ).expand(self.B, -1)
        return self.xi_min, self.xi_max

    def spike_uniforms(self, steps: int, *key: int) -> tuple[torch.Tensor | None, ...]:
        """Per-step uniforms (steps, B, N) for stochastic agent and model spikes, else None."""
        out = []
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
        )

    def agent_accumulate(self, ev: PolicyEvidence, a, pi, r) -> None:
        """Add one agent step to the evidence (SPEC §5)."""
        st = self.agent.state
        delta, post = policy_factors(a, pi, self.agent.p(), self.agent.R_pi)
        ev.add(delta, post, st.e, st.s_bar, r)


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


def awake(sys: System, game: int, rec=None) -> GameResult:
    """One real game: T_startup NOOP frames (model only), then up to T agent steps (SPEC §6).

    The model learns every step (unless frozen); the agent accumulates evidence with the real
    reward, plus planning evidence when ``n_fut > 0``, and is updated at the end of the game.
    """
    cfg, ph = sys.cfg, sys.cfg.phases
    B, D, dev, dt = sys.B, sys.spec.dim, sys.device, sys.dtype
    agent, model = sys.agent, sys.model
    agent_on = game >= cfg.agent.start_learn
    learn_awake = agent_on and cfg.agent.learn_awake
    n_fut = ph.n_fut if agent_on else 0
    every = 2 * n_fut
    n_plans = (ph.T - 1) // every if n_fut else 0

    xi = sys.tensor(np.stack([w.reset() for w in sys.worlds]))
    sys.xi_start = xi.clone()
    agent.reset()
    model.reset()
    alive = np.ones(B, bool)
    alive_t = torch.ones(B, dtype=torch.bool, device=dev)
    r_star = torch.zeros(B, dtype=dt, device=dev)
    noop = torch.zeros(B, dtype=torch.long, device=dev)
    ev = sys.evidence(ph.T) if learn_awake else None
    plan_ev = sys.evidence(n_plans * n_fut) if n_plans and cfg.agent.learn_dream else None
    u_act = sys.tensor(sys.streams.uniform((ph.T,), game, AWAKE, ACTION)).T.contiguous()
    steps = ph.T_startup + ph.T
    u_as, u_ms = sys.spike_uniforms(steps, game, AWAKE)

    sq_xi = torch.zeros(B, dtype=dt, device=dev)
    sq_r = torch.zeros(B, dtype=dt, device=dev)
    ent = torch.zeros(B, dtype=dt, device=dev)
    a_spk = torch.zeros(B, dtype=dt, device=dev)
    m_spk = torch.zeros(B, dtype=dt, device=dev)
    reward = np.zeros(B)
    n_model = np.zeros(B)
    n_agent = np.zeros(B)
    plan_t, plan_xi = [], []
    if rec is not None:
        rec.weights(sys)

    for t in range(steps):
        acting = t >= ph.T_startup
        k = t - ph.T_startup
        inter_before = sys.interactions.copy()
        planning = n_plans and (plan_ev is not None or rec is not None)
        if acting and planning and k > 0 and k % every == 0:
            traj = plan(sys, xi, plan_ev, game, k // every - 1, n_fut)
            plan_t.append(t)
            plan_xi.append(traj)
        xi_in = sys.xi_in(xi)
        if rec is not None:
            rec.frame(sys.worlds[0])
        if acting:
            a, pi = agent.act(xi_in, u_act[k], _u(u_as, t))
            a = torch.where(alive_t, a, noop)
        else:
            a, pi = noop, None
        dxi_hat, r_hat = model.predict(a, xi_in, _u(u_ms, t))
        a_np = a.cpu().numpy()
        nxt, r_np = np.empty((B, D)), np.zeros(B)
        for b, w in enumerate(sys.worlds):
            if alive[b]:
                x, r_b, done = w.step(int(a_np[b]))
                nxt[b], r_np[b] = x, r_b
                if done:
                    alive[b] = False
            else:
                nxt[b] = xi[b].cpu().numpy()
        xi_next = sys.tensor(nxt)
        r = sys.tensor(r_np)
        was_alive = alive_t
        # bookkeeping of what the model and agent saw
        sys.xi_min = torch.minimum(sys.xi_min, torch.where(was_alive[:, None], xi, sys.xi_min))
        sys.xi_max = torch.maximum(sys.xi_max, torch.where(was_alive[:, None], xi, sys.xi_max))
        if acting:
            alive_np = was_alive.cpu().numpy()
            reward += r_np * alive_np
            n_agent += alive_np
            sys.interactions += alive_np.astype(np.int64)
            ent -= (pi * torch.log(pi.clamp_min(1e-30))).sum(-1) * was_alive
            a_spk += agent.state.s.mean(-1) * was_alive
            if ev is not None:
                sys.agent_accumulate(ev, a, pi, r * was_alive)
        # the world model learns on (Δξ*, r*)
        r_star = cfg.model.r_trace * r_star + r
        target = model_targets(xi, xi_next, sys.delta_clip)
        eps_xi, eps_r = target - dxi_hat, r_star - r_hat
        learn_mask = was_alive.clone()
        frozen = cfg.model.freeze_after
        if frozen is not None:  # the model learns on a step iff interactions so far < K
            learn_mask &= torch.as_tensor(inter_before < frozen, device=dev)
        if rec is not None:
            rec.step(sys, xi, a if acting else None, r, pi, dxi_hat, r_hat, acting)
        if bool(learn_mask.any()):
            model.learn(eps_xi, eps_r, learn_mask)
        sq_xi += (eps_xi**2).mean(-1) * was_alive
        sq_r += eps_r**2 * was_alive
        m_spk += model.state.s.mean(-1) * was_alive
        n_model += was_alive.cpu().numpy()
        xi = xi_next
        alive_t = torch.tensor(alive, device=dev)  # a copy: `alive` changes in place
        if not alive.any():
            break

    if ev is not None or plan_ev is not None:
        G_rec, G_out = ev.total() if ev is not None else plan_ev.total()
        if ev is not None and plan_ev is not None:
            P_rec, P_out = plan_ev.total()
            G_rec, G_out = G_rec + P_rec, G_out + P_out
        agent.update(G_rec, G_out)
    if rec is not None:
        rec.frame(sys.worlds[0])
        rec.final(sys, xi)
        if plan_t:
            rec.set("plan.t", np.array(plan_t))
            rec.set("plan.xi", torch.stack(plan_xi).cpu().numpy())
        rec.weights(sys, suffix=".end")
    nm, na = np.maximum(n_model, 1), np.maximum(n_agent, 1)
    return GameResult(
        reward=reward,
        model_xi_error=np.sqrt(sq_xi.cpu().numpy() / nm),
        model_r_error=np.sqrt(sq_r.cpu().numpy() / nm),
        entropy=ent.cpu().numpy() / na,
        agent_rate=a_spk.cpu().numpy() / na,
        model_rate=m_spk.cpu().numpy() / nm,
        steps=n_agent,
    )


# ----------------------------------------------------------------------------- imagination


def imagine(
    sys: System,
    xi: torch.Tensor,
    n: int,
    ev: PolicyEvidence | None,
    u_act,
    u_as=None,
    u_ms=None,
    rec=None,
    t0: int = 0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """n steps in the model's world: the agent acts on ξ, ξ ← clip(ξ + Δξ̂), evidence with r̂.

    Shared by dreams and planning. Returns the trajectory (B, n+1, D) and Σ r̂ (B,).
    """
    lo, hi = sys.clip_range()
    traj = [xi]
    ret = torch.zeros(sys.B, dtype=sys.dtype, device=sys.device)
    for k in range(n):
        xi_in = sys.xi_in(xi)
        a, pi = sys.agent.act(xi_in, u_act[k], _u(u_as, t0 + k))
        dxi_hat, r_hat = sys.model.predict(a, xi_in, _u(u_ms, t0 + k))
        if ev is not None:
            sys.agent_accumulate(ev, a, pi, r_hat)
        if rec is not None:
            rec.step(sys, xi, a, r_hat, pi, dxi_hat, r_hat, True)
        xi = torch.minimum(torch.maximum(xi + dxi_hat, lo), hi)
        ret += r_hat
        traj.append(xi)
    return torch.stack(traj, dim=1), ret


def plan(
    sys: System, xi: torch.Tensor, ev: PolicyEvidence | None, game: int, j: int, n_fut: int
) -> torch.Tensor:
    """Plan j of this game: save both networks' state, imagine n_fut steps from the real ξ,
    restore the state (paper §Planning). Evidence goes to ``ev`` in its own trace."""
    saved = (sys.agent.snapshot(), sys.model.snapshot())
    u_act = sys.tensor(sys.streams.uniform((n_fut,), game, PLAN, j, ACTION)).T.contiguous()
    u_as, u_ms = sys.spike_uniforms(n_fut, game, PLAN, j)
    if ev is not None:
        ev.begin()
    traj, _ = imagine(sys, xi, n_fut, ev, u_act, u_as, u_ms)
    sys.agent.restore(saved[0])
    sys.model.restore(saved[1])
    return traj


def dream(sys: System, game: int, k: int, rec=None) -> np.ndarray:
    """Dream k after game ``game``: ξ_0 drawn at random (or the last start), T_warmup NOOP
    steps on ξ_0 without learning, then T_dream imagined steps; update the agent at the end.
    Returns the dream's Σ r̂ (B,)."""
    cfg, ph = sys.cfg, sys.cfg.phases
    agent, model = sys.agent, sys.model
    if ph.dream_init == "start":
        xi0 = sys.xi_start.clone()
    else:
        u = sys.tensor(sys.streams.uniform((sys.spec.dim,), game, DREAM, k, XI0))
        lo, hi = sys.xi_min, sys.xi_max
        xi0 = lo + u * (hi - lo)
    agent.reset()
    model.reset()
    steps = ph.T_warmup + ph.T_dream
    u_as, u_ms = sys.spike_uniforms(steps, game, DREAM, k)
    u_act = sys.tensor(sys.streams.uniform((ph.T_dream,), game, DREAM, k, ACTION)).T.contiguous()
    if rec is not None:
        rec.weights(sys)
    noop = torch.zeros(sys.B, dtype=torch.long, device=sys.device)
    xi_in0 = sys.xi_in(xi0)
    zero = torch.zeros(sys.B, dtype=sys.dtype, device=sys.device)
    for t in range(ph.T_warmup):
        agent.step(xi_in0, _u(u_as, t))
        agent.pi = agent.policy()
        dxi_hat, r_hat = model.predict(noop, xi_in0, _u(u_ms, t))
        if rec is not None:
            rec.step(sys, xi0, None, zero, agent.pi, dxi_hat, r_hat, True)
    learn = cfg.agent.learn_dream
    ev = sys.evidence(ph.T_dream) if learn else None
    traj, ret = imagine(sys, xi0, ph.T_dream, ev, u_act, u_as, u_ms, rec, t0=ph.T_warmup)
    if ev is not None:
        agent.update(*ev.total())
    if rec is not None:
        rec.final(sys, traj[:, -1])
        rec.weights(sys, suffix=".end")
    return ret.cpu().numpy()

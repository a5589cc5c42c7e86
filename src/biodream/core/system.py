"""The B realizations of the two-module network and their worlds (:class:`System`): it steps
the worlds and the networks and holds what that needs: the worlds, the networks, the keyed
random streams (:class:`Streams`), the input code and the range of ξ seen awake. The phases
(:mod:`biodream.core.phases`) say what happens in a game, a dream, a plan; the run's research
variants are a value of their own (:class:`biodream.core.variant.Variants`) that the game loop
builds and passes to the phases.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from biodream.core.config import Config
from biodream.core.inputs import InputCode, XiRange, n_inputs
from biodream.core.networks import Agent, Transition, WorldModel
from biodream.core.plasticity import PolicyEvidence
from biodream.worlds.base import World, WorldSpec, step_all

# Stream purposes: every random draw is keyed (seed, realization, game, purpose, k).
INIT, WORLD, AWAKE, DREAM, PLAN, BRANCH = 0, 1, 2, 3, 4, 5
SLEEP_REPLAY = 7  # 6: biodream.diagnostics.counterfactual's rollouts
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
    """B realizations of the two-module network and their worlds, advancing together.

    It holds exactly: the config, the world spec and worlds, the agent and the world model,
    the keyed streams, the device and dtype, the real interactions per realization, the
    range of ξ seen awake (``xi_range``), whether the worlds are exact (``exact_world``),
    and what it derives from the config (``input_code``, ``delta_clip``). Not the run's
    variants: the phases receive them (``hooks``) from their caller."""

    cfg: Config
    spec: WorldSpec
    worlds: list[World]
    agent: Agent
    model: WorldModel
    streams: Streams
    device: torch.device
    dtype: torch.dtype
    interactions: np.ndarray  # (B,) agent steps in the real world
    xi_range: XiRange
    """What the realizations have seen of ξ awake: its range and the last game's ξ_0."""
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
            xi_range=XiRange(spec, B, dtype, device),
        )

    # -- small helpers -------------------------------------------------------------
    @property
    def B(self) -> int:
        return self.cfg.realizations

    def tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), dtype=self.dtype).to(self.device)

    def xi_in(self, xi: torch.Tensor) -> torch.Tensor:
        """What the networks read of ξ: ξ_in = (ξ - offset) / scale, about [0, 1], or its
        population code (``inputs.code``, :mod:`biodream.core.inputs`)."""
        return self.input_code(xi)

    def __post_init__(self):
        self.input_code = InputCode.of_world(self.spec, self.cfg.inputs, self.dtype, self.device)
        self.delta_clip = (
            self.cfg.model.delta_clip
            if self.cfg.model.delta_clip is not None
            else self.spec.delta_clip
        )

    def with_cfg(self, cfg: Config) -> System:
        """The same worlds, networks, streams and ξ range (shared, not copied)
        under another config: what ``biodream diagnose`` runs its dream forms and plans on."""
        return dataclasses.replace(self, cfg=cfg)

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

    def evidence(
        self, capacity: int, value: Callable[[torch.Tensor], torch.Tensor] | None
    ) -> PolicyEvidence:
        """Empty policy evidence for ``capacity`` agent steps, with the value V(s̄) the
        caller gives (the variants' hook ``value``: ``Variants.value_fn``), or None."""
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
            value=value,
        )

    def reset_worlds(self) -> torch.Tensor:
        """Start a real game: every world reset (then ``phases.reset_noops`` NOOP steps in
        all, counting the world's own), ξ_0 (B, D) kept as ``xi_range.start``."""
        x = np.stack([w.reset() for w in self.worlds])
        n = self.cfg.phases.reset_noops
        for _ in range(0 if n is None else n - getattr(self.worlds[0], "reset_noops", 0)):
            x = np.stack([xb for xb, _, _ in step_all(self.worlds, [0] * self.B)])
        xi = self.tensor(x)
        self.xi_range.start.copy_(xi)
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
        self.xi_range.observe(xi, live)
        learn, frozen = live.clone(), self.cfg.model.freeze_after
        if frozen is not None:
            learn &= torch.as_tensor(self.interactions < frozen, device=self.device)
        if acting:
            self.interactions += live_np.astype(np.int64)
        return Transition(xi, a, self.tensor(nxt), self.tensor(r_np), live, learn, r_np, live_np)

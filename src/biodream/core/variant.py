"""The named hooks through which research variants change the paper's phases.

The phases (:mod:`biodream.core.phases`) call these hooks at fixed points and name no variant;
each variant (:mod:`biodream.variants`, one module and one config key each) overrides the
hooks it needs. :class:`Variants` calls every active variant in the registry's order.

The hooks:

- ``wants_evidence(on)``, ``keeps(on)``: what an awake game must gather for the variant
  (the game's policy evidence; its inputs ``"inputs"`` or emulator states ``"states"``);
- ``after_game(system, hooks, ev, result, on)``: after the game's own agent update
  (``hooks``: all the run's variants, the :class:`Variants` calling it);
- ``counter(system)``: a per-dream rule of which imagined steps count, or None;
- ``credit(r, r_ev, live)``: the reward a dreamed or planned step credits to the evidence;
- ``dream_mask()``: where a dream may update the agent, (B,) bool, or None;
- ``source(system, start, carry)``: what moves ξ and gives the reward in a branched dream;
- ``more_dreams`` and ``dream_more(system, hooks, game, carry, result, ret)``: dreams
  after a game's own;
- ``has_value`` and ``value(s_bar)``: a value V(s̄) whose TD error the evidence credits
  instead of the reward;
- ``optimizer(dream)``: the Adam state an agent update steps (``dream``: a dream's or a
  replay's), or None (the agent's own);
- ``tensors()``, ``load_tensors(t)``: the variant's state in a checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

Counter = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""A dream's rule of which steps count: (ξ before the step, live (B,) bool) → live."""


class Variant:
    """A research variant beside the paper's phases; every hook does nothing by default."""

    name = ""
    more_dreams = False
    """Whether the variant adds dreams after each game (:meth:`dream_more`)."""

    def wants_evidence(self, on: bool) -> bool:
        """Whether an awake game must gather its policy evidence (``on``: the agent learns)."""
        return False

    def keeps(self, on: bool) -> set[str]:
        """What an awake game must keep for the dreams after it: "inputs", "states"."""
        return set()

    def after_game(self, system: Any, hooks: Variants, ev: Any, result: Any, on: bool) -> None:
        """After an awake game's agent update (``ev``: its evidence, or None; ``hooks``: all
        the run's variants)."""

    def counter(self, system: Any) -> Counter | None:
        """A fresh rule of which steps of one dream count, or None (every step counts)."""
        return None

    def credit(self, r: torch.Tensor, r_ev: torch.Tensor, live: Any) -> torch.Tensor:
        """The reward an imagined step adds to the evidence: ``r`` the step's reward (r̂),
        ``r_ev`` what the earlier variants made of it (r̂ where live, else 0)."""
        return r_ev

    def dream_mask(self) -> torch.Tensor | None:
        """Where a dream may update the agent, (B,) bool; None: everywhere."""
        return None

    def source(self, system: Any, start: Any, carry: Any) -> Any:
        """What moves ξ and credits the reward in a branched dream; None: the model."""
        return None

    def dream_more(
        self, system: Any, hooks: Variants, game: int, carry: Any, result: Any, ret: Any
    ) -> None:
        """The variant's dreams after game ``game`` (learning on), under all the run's
        variants ``hooks``; adds their Σ r to ``ret`` (B,) in place, one dream at a time."""
        raise NotImplementedError

    has_value = False
    """Whether the variant gives the evidence a value (:meth:`value`)."""

    def value(self, s_bar: torch.Tensor) -> torch.Tensor:
        """V(s̄) (B,) of the agent's s̄ (B, N) at a step: the evidence credits the TD error
        δ_t = r_t + V_t+1 - V_t instead of r_t (:meth:`PolicyEvidence.credit`)."""
        raise NotImplementedError

    def optimizer(self, dream: bool) -> Any:
        """The Adam state of the agent's W^A and R^π that an update steps (``dream``: a
        dream's or a replay's update), or None: the agent's own."""
        return None

    def tensors(self) -> dict[str, torch.Tensor]:
        """The state a checkpoint must carry (names are part of the checkpoint format)."""
        return {}

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`tensors` saved (a missing entry raises KeyError)."""


class Variants:
    """The active variants of a run, in the registry's order, behind the hooks."""

    def __init__(self, active: list[Variant] | None = None):
        self.active = list(active or [])

    def __getitem__(self, name: str) -> Variant:
        for v in self.active:
            if v.name == name:
                return v
        raise KeyError(name)

    def __contains__(self, name: str) -> bool:
        return any(v.name == name for v in self.active)

    def wants_evidence(self, on: bool) -> bool:
        return any(v.wants_evidence(on) for v in self.active)

    def keeps(self, on: bool) -> set[str]:
        return set().union(*(v.keeps(on) for v in self.active))

    def after_game(self, system: Any, ev: Any, result: Any, on: bool) -> None:
        for v in self.active:
            v.after_game(system, self, ev, result, on)

    def counters(self, system: Any) -> list[Counter]:
        return [c for c in (v.counter(system) for v in self.active) if c is not None]

    def credit(self, r: torch.Tensor, r_ev: torch.Tensor, live: Any) -> torch.Tensor:
        for v in self.active:
            r_ev = v.credit(r, r_ev, live)
        return r_ev

    def dream_mask(self) -> torch.Tensor | None:
        masks = [m for m in (v.dream_mask() for v in self.active) if m is not None]
        if not masks:
            return None
        out = masks[0]
        for m in masks[1:]:
            out = out & m
        return out

    def source(self, system: Any, start: Any, carry: Any) -> Any:
        for v in self.active:
            src = v.source(system, start, carry)
            if src is not None:
                return src
        return None

    @property
    def more_dreams(self) -> bool:
        return any(v.more_dreams for v in self.active)

    def dream_more(self, system: Any, game: int, carry: Any, result: Any, ret: Any) -> None:
        for v in self.active:
            if v.more_dreams:
                v.dream_more(system, self, game, carry, result, ret)

    @property
    def has_value(self) -> bool:
        return any(v.has_value for v in self.active)

    def value(self, s_bar: torch.Tensor) -> torch.Tensor:
        """The first variant's value that has one."""
        return next(v for v in self.active if v.has_value).value(s_bar)

    @property
    def value_fn(self) -> Callable[[torch.Tensor], torch.Tensor] | None:
        """:meth:`value` where a variant has one, else None: what ``System.evidence`` takes."""
        return self.value if self.has_value else None

    def optimizer(self, dream: bool) -> Any:
        for v in self.active:
            opt = v.optimizer(dream)
            if opt is not None:
                return opt
        return None

    def tensors(self) -> dict[str, torch.Tensor]:
        out: dict[str, torch.Tensor] = {}
        for v in self.active:
            out.update(v.tensors())
        return out

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        for v in self.active:
            v.load_tensors(t)

"""The world interface: what the networks see of an environment, and nothing more.

A world turns an environment's observation into the world state ξ (a small float vector,
in the world's raw units, e.g. RAM bytes), maps the agent's K discrete actions to the
environment's, gives the valid range of ξ and draws frames: the real one, and one drawn
from a (possibly dreamed) ξ.  The networks only ever read ``xi_in = (xi - xi_offset) /
xi_scale`` (about [0, 1]).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

CALIBRATION_SEED = 12345
"""Seed of the separate env a world's ξ scaling is calibrated in (random policy), the same
for every run, so that every realization sees ξ_in on the same scale."""


class WorldError(ValueError):
    """A world that cannot be made (unknown name, bad option, missing file)."""


class UntrustedState(WorldError):
    """A saved world state only unpickling could restore: never loaded unless trusted."""


@dataclass(frozen=True)
class WorldSpec:
    """Static facts of a world, shared by all its realizations."""

    name: str
    action_names: tuple[str, ...]
    """The agent's K actions; index 0 must be the world's NOOP."""
    xi_names: tuple[str, ...]
    """The D world variables."""
    xi_offset: np.ndarray
    """(D,) subtracted from ξ before it enters a network."""
    xi_scale: np.ndarray
    """(D,) ξ_in = (ξ - offset) / scale, about [0, 1]."""
    xi_low: np.ndarray | None
    """(D,) valid range of ξ (dreams are clipped to it), None: the range observed awake."""
    xi_high: np.ndarray | None
    delta_clip: float | None
    """Model targets with |Δξ*| above this are set to 0 (teleports); None: never."""

    @property
    def n_actions(self) -> int:
        return len(self.action_names)

    @property
    def dim(self) -> int:
        return len(self.xi_names)


def step_all(
    worlds: Sequence[World], actions: Sequence[int]
) -> list[tuple[np.ndarray, float, bool]]:
    """``w.step(a)`` for each world and action, through the worlds' ``step_many`` (the
    realizations of a batch share a world class)."""
    return type(worlds[0]).step_many(worlds, actions) if len(worlds) else []


IN_PLAY = {
    "pong-ram": lambda xi: (xi[..., 3] > 8) & (xi[..., 0] > 8) & (xi[..., 0] < 200),
}
"""World name → whether the ball is in play, from ξ (..., D) in raw units (numpy or torch):
Pong's RAM ball_y is 0 and ball_x 0 or 205 between points. Used by ``biodream diagnose``
and ``phases.dream_stop_out_of_play``."""


class World(ABC):
    """One realization's environment. Make several for a batch: they share nothing."""

    spec: WorldSpec

    @abstractmethod
    def reset(self) -> np.ndarray:
        """Start a new episode; returns ξ_0 (D,) float64."""

    @abstractmethod
    def step(self, action: int) -> tuple[np.ndarray, float, bool]:
        """Apply agent action ``action`` (0..K-1); returns (ξ_next, reward, episode_over)."""

    @classmethod
    def step_many(
        cls, worlds: Sequence[World], actions: Sequence[int]
    ) -> list[tuple[np.ndarray, float, bool]]:
        """``w.step(a)`` for each world and action, with the same numbers; a world class
        may do parts of it for all worlds at once (``AtariWorld``: one encoder call)."""
        return [w.step(int(a)) for w, a in zip(worlds, actions, strict=True)]

    @abstractmethod
    def frame(self) -> np.ndarray:
        """The current real frame as uint8 (H, W) or (H, W, 3)."""

    def sources(self) -> dict[str, Any]:
        """The files this world was made from beyond its code (e.g. an encoder's weights and
        their SHA-256), kept in the run's ``timing.json``; none by default."""
        return {}

    def draw_bounds(self, D: int) -> tuple[np.ndarray, np.ndarray]:
        """The range of ξ that :meth:`draw`'s bars span: the spec's bounds, else [0, 1]."""
        lo = self.spec.xi_low if self.spec.xi_low is not None else np.zeros(D)
        hi = self.spec.xi_high if self.spec.xi_high is not None else np.ones(D)
        return lo, hi

    def draw(self, xi: np.ndarray) -> np.ndarray:
        """A frame drawn from a world state ξ (used to watch dreams). Default: a bar chart."""
        D = len(xi)
        img = np.zeros((64, 8 * D), np.uint8)
        lo, hi = self.draw_bounds(D)
        frac = np.clip((np.asarray(xi) - lo) / np.maximum(hi - lo, 1e-9), 0, 1)
        for k in range(D):
            img[64 - int(frac[k] * 63) - 1 :, 8 * k + 1 : 8 * k + 7] = 255
        return img

    def get_state(self) -> bytes:
        """Serialized environment state (random streams included), for exact resume."""
        raise NotImplementedError(f"{type(self).__name__} cannot be checkpointed")

    def set_state(self, state: bytes) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot be checkpointed")

    def clone_state(self) -> Any:
        """The state of the environment now, random streams included, to go back to with
        :meth:`restore_state` in this process (the ceiling dreams, :mod:`biodream.variants.ceiling`,
        branch from it); default: :meth:`get_state`'s bytes."""
        return self.get_state()

    def restore_state(self, state: Any) -> None:
        """Put back a state of :meth:`clone_state`: the world then runs on bit for bit as
        it ran from there."""
        self.set_state(state)

    def close(self) -> None:  # noqa: B027 - optional hook, most worlds need nothing
        """Free the environment."""

"""Worlds by name: ``make_world("pong-ram", seed)``; ``WORLDS`` lists them.

Options (``make_world(name, seed, **options)``, ``Config.world_options``) are checked here,
in one place: an unknown world, an unknown option or a bad value raises :class:`WorldError`
with a one-line message naming the valid choices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from biodream.worlds.base import World, WorldError, WorldSpec

__all__ = [
    "WORLDS",
    "World",
    "WorldError",
    "WorldSpec",
    "check_world",
    "is_atari",
    "make_world",
    "world_defaults",
    "world_options",
]

WORLDS: dict[str, str] = {
    "pong-ram": "Pong, ξ = RAM bytes (ball x, opponent y, player y, ball y); 3 actions",
    "pong-pixels": "Pong, ξ = random Gaussian projection (D = dim) of black/white pixels",
    "boxing-pixels": "Boxing, ξ = 36-d autoencoder code of the gray frame; 18 actions",
    "gym:<EnvId>": "any Gymnasium env with Discrete actions and a Box observation",
    "toy-bandit": "synthetic: only action 1 pays (+1 per step); a known answer for tests",
    "toy-track": "synthetic: move a point onto a target (+1 per step near it)",
}


@dataclass(frozen=True)
class _Opt:
    kind: type
    lo: float | None = None
    hi: float | None = None
    help: str = ""

    def check(self, world: str, name: str, value: Any) -> Any:
        ok = isinstance(value, self.kind) and not isinstance(value, bool)
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if self.kind is str and hasattr(value, "__fspath__"):
            value, ok = str(value), True
        if not ok:
            raise WorldError(
                f"{world}: option {name}={value!r} must be {self.kind.__name__} ({self.help})"
            )
        if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
            lo = "-inf" if self.lo is None else self.lo
            hi = "inf" if self.hi is None else self.hi
            rng = f"{lo}..{hi}"
            raise WorldError(f"{world}: option {name}={value!r} outside {rng} ({self.help})")
        return value


_ATARI = {
    "sticky": _Opt(float, 0.0, 1.0, "sticky-action probability, default 0.25"),
    "frameskip": _Opt(int, 1, 64, "emulator frames per step, default 4"),
}
_PROJECTION = {
    "dim": _Opt(int, 1, 100_000, "D of the random projection, default 4"),
    "projection_seed": _Opt(int, 0, None, "seed of the projection matrix F, default 0"),
}
_OPTIONS: dict[str, dict[str, _Opt]] = {
    "pong-ram": _ATARI,
    "pong-pixels": {**_PROJECTION, **_ATARI},
    "boxing-pixels": {
        "encoder": _Opt(str, help="directory saved by `biodream encoder train`"),
        "encoder_arch": _Opt(str, help="paper or conv: the encoder's architecture, checked"),
        **_ATARI,
    },
    "toy-bandit": {
        "rewarded": _Opt(int, 0, None, "the action that pays, default 1"),
        "n_actions": _Opt(int, 2, None, "number of actions, default 3"),
    },
    "toy-track": {},
    "gym": {
        "encoder": _Opt(str, help="identity, projection or an autoencoder directory"),
        **_PROJECTION,
    },
}


ATARI_WORLDS = ("pong-ram", "pong-pixels", "boxing-pixels")
"""The worlds that are Atari games (ale-py)."""


def is_atari(name: str) -> bool:
    """An Atari game: one of :data:`ATARI_WORLDS`, or a Gymnasium id of ale-py's
    (``gym:ALE/Pong-v5``, ``gym:ale_py:ALE/Pong-v5``)."""
    return name in ATARI_WORLDS or (name.startswith("gym:") and "ALE/" in name[4:])


def world_defaults(name: str) -> dict[str, dict[str, int]]:
    """The world's own defaults, applied by :func:`biodream.core.config.resolve` to each key the
    user does not set: none for Atari games (the preset's: 20 NOOP start-up frames, the
    NOOPs of SPEC §6 after which Pong serves, and learning from the preset's game). For
    every other world, no start-up frames (its "action 0" is no NOOP, and its episode can
    end in them: CartPole falls within 20 pushes to the left, and the agent never acts) and
    learning from the first game (the presets' start_learn is the Atari protocol's)."""
    if is_atari(name):
        return {}
    return {"phases": {"T_startup": 0}, "agent": {"start_learn": 0}}


def world_options(name: str) -> dict[str, str]:
    """The options a world accepts: name → help."""
    key = "gym" if name.startswith("gym:") else name
    if key not in _OPTIONS:
        raise WorldError(f"unknown world {name!r} (valid: {', '.join(WORLDS)})")
    return {k: o.help for k, o in _OPTIONS[key].items()}


def _checked(name: str, options: dict[str, Any]) -> dict[str, Any]:
    key = "gym" if name.startswith("gym:") else name
    schema = _OPTIONS[key]
    out = {}
    for k, v in options.items():
        if k not in schema:
            valid = ", ".join(schema) or "none"
            raise WorldError(f"{name}: unknown option {k!r} (valid: {valid})")
        if v is not None:  # None: the world's default
            out[k] = schema[k].check(name, k, v)
    return out


def check_world(name: str, options: dict[str, Any]) -> None:
    """Refuse an unknown world, an unknown option or a bad value, as :func:`make_world`
    would, without making the world (nothing imported, nothing allocated): for checking
    every config before anything is created."""
    world_options(name)
    if name.startswith("gym:") and not name[4:]:
        raise WorldError("gym:<EnvId> needs an env id, e.g. gym:CartPole-v1")
    _checked(name, options)


def make_world(name: str, seed: int, **options: Any) -> World:
    """One realization's world. ``seed`` seeds its environment (once, at construction)."""
    if name.startswith("gym:"):
        env_id = name[4:]
        if not env_id:
            raise WorldError("gym:<EnvId> needs an env id, e.g. gym:CartPole-v1")
        from biodream.worlds.gym_world import GymWorld

        return GymWorld(env_id, seed, **_checked(name, options))
    from biodream.worlds import atari, toy

    # the concrete classes' constructors take (seed, **options); World itself declares none
    classes: dict[str, Callable[..., World]] = {
        "pong-ram": atari.PongRam,
        "pong-pixels": atari.PongPixels,
        "boxing-pixels": atari.BoxingPixels,
        "toy-bandit": toy.ToyBandit,
        "toy-track": toy.ToyTrack,
    }
    if name not in classes:
        raise WorldError(f"unknown world {name!r} (valid: {', '.join(WORLDS)})")
    return classes[name](seed, **_checked(name, options))

"""Research variants beside the paper's phases: one module and one config key each, behind
the hooks of :mod:`biodream.core.variant` that the phases call.

A built-in variant is one module here with a ``make(system)`` that returns its
:class:`~biodream.core.variant.Variant` (None when its config key is off), and its name in
:data:`MODULES`; the order of :data:`MODULES` is the order in which hooks run.

A variant of the user's own is registered from the user's file with
:func:`register_variant` and turned on by its name in ``Config.variants`` (name → its
options; ``--set variants.NAME.OPTION=VALUE``). User variants run after the built-in ones,
in the order of their names. A run's config only names a variant: the module that
registers it is imported by the user's own command line (``biodream --plugin FILE``, or
the ``BIODREAM_PLUGINS`` environment variable it sets for the run's workers), never by a
run directory.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biodream.core.config import ConfigError
from biodream.core.variant import Variant, Variants
from biodream.variants import (
    baseline,
    branch,
    critic,
    dream_adam,
    emulator,
    gate,
    replay,
    sleep_replay,
    stop,
)

if TYPE_CHECKING:
    from biodream.core.config import Config
    from biodream.core.phases import System

MODULES = (replay, critic, dream_adam, gate, baseline, stop, branch, emulator, sleep_replay)
"""The built-in variants, in the order their hooks run (an awake game's extra updates:
replay, then the critic, then the gate's note of the game; the model's sleep replay last,
after the gate has read the game's own model error)."""

PLUGINS_ENV = "BIODREAM_PLUGINS"
"""Files or modules (separated by ``os.pathsep``) that register user variants, imported
before a run's variants are built: set by ``biodream --plugin``, inherited by its workers."""


@dataclass(frozen=True)
class UserVariant:
    """A registered variant of the user's: ``make(system, options)`` returns its
    :class:`~biodream.core.variant.Variant`; ``defaults`` are its options (the only keys
    allowed)."""

    name: str
    make: Callable[[Any, dict[str, Any]], Variant]
    defaults: dict[str, Any] = field(default_factory=dict)


_REGISTRY: dict[str, UserVariant] = {}
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


def register_variant(
    name: str,
    make: Callable[[Any, dict[str, Any]], Variant] | None = None,
    defaults: Mapping[str, Any] | None = None,
) -> Any:
    """Register a variant of your own under ``name`` (lower case, digits, ``_``), so that
    ``Config.variants[name]`` (``--set variants.NAME.OPTION=VALUE``) turns it on.
    ``make(system, options)`` builds its :class:`~biodream.core.variant.Variant` for a run's
    :class:`~biodream.core.system.System`; ``options`` are ``defaults`` updated by the config's.
    Used as a call or as a decorator of ``make``; registering a name again replaces it
    (a re-imported file), a built-in name is refused."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"register_variant: name {name!r} (lower case, digits and _ only)")
    builtin = {m.__name__.rsplit(".", 1)[-1] for m in MODULES}
    if name in builtin:
        raise ValueError(f"register_variant: {name!r} is a built-in variant's name")

    def register(fn: Callable[[Any, dict[str, Any]], Variant]) -> Callable:
        _REGISTRY[name] = UserVariant(name, fn, dict(defaults or {}))
        return fn

    return register if make is None else register(make)


def registered() -> dict[str, UserVariant]:
    """The user variants registered in this process, by name."""
    return dict(_REGISTRY)


def load_plugins(specs: str | None = None) -> list[str]:
    """Import each plugin of ``specs`` (default: :data:`PLUGINS_ENV`): a ``.py`` file
    (imported by path, once) or a module name (from ``sys.path`` and the current folder).
    Returns the specs imported; one that cannot be imported is a one-line ConfigError."""
    specs = os.environ.get(PLUGINS_ENV, "") if specs is None else specs
    done = []
    for spec in (s.strip() for s in specs.split(os.pathsep)):
        if not spec:
            continue
        try:
            if spec.endswith(".py"):
                path = Path(spec).resolve()
                mod_name = f"biodream_plugin_{path.stem}"
                if getattr(sys.modules.get(mod_name), "__file__", None) != str(path):
                    loader = importlib.util.spec_from_file_location(mod_name, path)
                    if loader is None or loader.loader is None or not path.is_file():
                        raise ImportError(f"no such file: {spec}")
                    module = importlib.util.module_from_spec(loader)
                    sys.modules[mod_name] = module
                    loader.loader.exec_module(module)
            else:
                if os.getcwd() not in sys.path:
                    sys.path.append(os.getcwd())  # the user's own folder, named by the user
                importlib.import_module(spec)
        except ConfigError:
            raise
        except Exception as err:  # the user's code: its first line, never a traceback
            text = str(err).strip().splitlines()
            raise ConfigError(
                f"plugin {spec}: {type(err).__name__}: {text[0] if text else ''}".rstrip(": ")
            ) from None
        done.append(spec)
    return done


def check(cfg: Config) -> dict[str, dict[str, Any]]:
    """The options of each user variant ``cfg`` turns on (its defaults updated), after
    importing the plugins; an unknown name or option is a one-line ConfigError."""
    wanted = dict(getattr(cfg, "variants", {}) or {})
    if wanted and any(n not in _REGISTRY for n in wanted):
        load_plugins()
    out = {}
    for name, options in sorted(wanted.items()):
        if name not in _REGISTRY:
            known = ", ".join(sorted(_REGISTRY)) or "none registered"
            raise ConfigError(
                f"variant {name!r} is not registered ({known}): pass the file that registers "
                f"it with --plugin FILE (or {PLUGINS_ENV})"
            )
        v = _REGISTRY[name]
        extra = sorted(set(options or {}) - set(v.defaults))
        if extra:
            valid = ", ".join(sorted(v.defaults)) or "none"
            raise ConfigError(f"variant {name}: unknown option {extra[0]!r} (valid: {valid})")
        out[name] = {**v.defaults, **(options or {})}
    return out


def build(system: System) -> Variants:
    """The variants that ``system.cfg`` turns on: the built-in ones, then the user's."""
    active = [v for m in MODULES if (v := m.make(system)) is not None]
    for name, options in check(system.cfg).items():
        variant = _REGISTRY[name].make(system, options)
        if not isinstance(variant, Variant):
            raise ConfigError(f"variant {name}: make() returned {type(variant).__name__}, "
                              "not a biodream Variant")  # fmt: skip
        variant.name = variant.name or name
        active.append(variant)
    return Variants(active)

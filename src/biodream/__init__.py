"""biodream: dreaming and planning in recurrent LIF spiking networks (Capone & Paolucci),
batched over realizations in PyTorch. See README.md, docs/api.md and docs/CONTRACTS.md.

The names a notebook needs (docs/api.md)::

    import biodream
    cfg = biodream.resolve("authors", world="pong-ram", realizations=2, games=100)
    run = biodream.train(cfg, "runs/nb")
    run.metrics.reward, run.plot(), run.dream_env(0)
    biodream.load_run("runs/main")
    biodream.register_variant("mine", make, defaults)   # a variant of your own
    biodream.register_panel(biodream.Panel(...))         # a panel of your own


They are imported on first use, so ``import biodream`` stays cheap. Importing biodream
also registers its world model with Gymnasium as ``biodream/Dream-v0``
(``gymnasium.make("biodream/Dream-v0", run_dir=...)``).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("biodream")
except PackageNotFoundError:  # run from a source tree that is not installed
    __version__ = "0.1.0"

_EXPORTS = {
    "Config": "biodream.core.config",
    "resolve": "biodream.core.config",
    "train": "biodream.api",
    "load_run": "biodream.api",
    "Run": "biodream.api",
    "load_metrics": "biodream.experiments.curve_stats",
    "plot_run": "biodream.experiments.figures",
    "DreamEnv": "biodream.interop.dream_env",
    "Variant": "biodream.core.variant",
    "register_variant": "biodream.variants",
    "Panel": "biodream.experiments.panels",
    "register_panel": "biodream.experiments.runner",
}
"""Exported name → the module that defines it (imported when the name is first used)."""

__all__ = ["__version__", *_EXPORTS]

DREAM_ENV_ID = "biodream/Dream-v0"


MOVED = {
    "config": "core.config",
    "neurons": "core.neurons",
    "plasticity": "core.plasticity",
    "optimizers": "core.optimizers",
    "networks": "core.networks",
    "system": "core.system",
    "inputs": "core.inputs",
    "phases": "core.phases",
    "hooks": "core.variant",
    "recording": "core.recording",
    "ceiling": "variants.ceiling",
    "runs": "run.directory",
    "safe_io": "run.safe_io",
    "checkpoints": "run.checkpoints",
    "verified": "run.trained_state",
    "trained": "run.trained_networks",
    "provenance": "run.provenance",
    "training": "run.training",
    "panels": "experiments.registry",
    "scheduling": "experiments.scheduling",
    "parallel": "experiments.parallel",
    "stats": "experiments.curve_stats",
    "figures": "experiments.figures",
    "sweep": "experiments.sweep",
    "confirm": "experiments.confirmation",
    "diagnose": "diagnostics.dream_effect",
    "counterfactual": "diagnostics.counterfactual",
    "watch": "diagnostics.dream_viewer",
    "bench": "diagnostics.bench",
    "importgraph": "diagnostics.importgraph",
}
"""The flat module names of biodream 0.1 → where they live now. ``import biodream.panels``
(as the committed study scripts in docs/results/ do) gets the same module object as
``import biodream.experiments.panels``; ``biodream.experiments`` itself is now the package,
which lends the runner's names."""


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves ``biodream.<old name>`` to the module it became (:data:`MOVED`)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        old = fullname.removeprefix("biodream.")
        if fullname.startswith("biodream.") and old in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec: Any) -> Any:
        return importlib.import_module("biodream." + MOVED[spec.name.removeprefix("biodream.")])

    def exec_module(self, module: Any) -> None:
        """The module it resolves to is already executed."""


sys.meta_path.append(_MovedModules())


def __getattr__(name: str) -> Any:
    if name in MOVED:
        return importlib.import_module("biodream." + MOVED[name])
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'biodream' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


def _register_dream_env() -> None:
    """``gymnasium.make("biodream/Dream-v0", run_dir=...)``: the entry point is a string, so
    nothing of torch or the env is imported until an env is made."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; a broken install only loses gym.make
        return
    if DREAM_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=DREAM_ENV_ID,
            entry_point="biodream.interop.dream_env:DreamEnv",
            # DreamEnv truncates itself after T_dream (or max_steps) steps
            max_episode_steps=None,
        )


_register_dream_env()

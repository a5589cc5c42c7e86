"""The paper's experiments: panels declared as data (:mod:`~biodream.experiments.panels`),
running them (:mod:`~biodream.experiments.runner`: train every condition, then draw),
which trainings a set of conditions still needs (:mod:`~biodream.experiments.scheduling`),
where they run (:mod:`~biodream.experiments.parallel`), grids of ``--set`` values
(:mod:`~biodream.experiments.sweep`), learning-curve statistics
(:mod:`~biodream.experiments.curve_stats`), figures, and what every pre-registered
confirmation report does (:mod:`~biodream.experiments.confirmation`).

The runner's public names (``run_panels``, ``reproduce``, ``register_panel``, ...) are also
reachable here, imported on first use."""

from __future__ import annotations

import importlib
from typing import Any

RUNNER = frozenset(
    {
        "register_panel",
        "run_panel",
        "PanelRun",
        "run_panels",
        "draw_plan",
        "draw_from_run",
        "lock_panel",
        "games_recorded",
        "panel_status",
        "format_status",
        "reproduce",
        "redraw",
    }
)
"""The public names of :mod:`~biodream.experiments.runner` lent to the package."""


def __getattr__(name: str) -> Any:
    if name in RUNNER:
        return getattr(importlib.import_module("biodream.experiments.runner"), name)
    raise AttributeError(f"module 'biodream.experiments' has no attribute {name!r}")

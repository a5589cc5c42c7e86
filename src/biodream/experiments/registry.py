"""Every panel biodream knows, by name: the paper's (:mod:`~biodream.experiments.paper`),
this project's studies (:mod:`~biodream.experiments.studies`) and a user's own
(:func:`biodream.register_panel`).

It also lends the names of :mod:`~biodream.experiments.panels` and
:mod:`~biodream.experiments.studies`, so ``biodream.panels`` (the flat name of 0.1, which
the committed study scripts import) reads as it did."""

from __future__ import annotations

from typing import Any

from biodream.experiments.panels import *  # noqa: F403
from biodream.experiments.panels import ExperimentError, Panel
from biodream.experiments.paper import PAPER
from biodream.experiments.studies import *  # noqa: F403
from biodream.experiments.studies import STUDIES

PANELS: dict[str, Panel] = {p.name: p for p in (*PAPER, *STUDIES)}
"""Every panel, by name (a user's registered panel joins it)."""

BUILTIN_PANELS = frozenset(PANELS)
"""The names of the panels biodream defines (a user's panel may not take one)."""


def get_panel(name: str) -> Panel:
    try:
        return PANELS[name]
    except KeyError:
        raise ExperimentError(
            f"unknown panel {name!r} (valid: {', '.join(PANELS)}; see `biodream list`)"
        ) from None


LIST_WIDTH = 100
"""Line width of ``biodream list``."""


def panels_data() -> list[dict[str, Any]]:
    """Every panel as plain data (``biodream list --json``)."""
    return [
        {
            "panel": p.name,
            "title": p.title,
            "world": p.world,
            "realizations": p.realizations,
            "games": p.games,
            "paper": p.paper,
            "conditions": {k: list(v) for k, v in p.conditions.items()},
            "reports": p.reports,
        }
        for p in PANELS.values()
    ]


def list_panels(width: int = LIST_WIDTH) -> str:
    """Every panel, for ``biodream list``: a header line (panel, world, runs), then its
    conditions and what the paper reports, wrapped to ``width`` characters."""
    import textwrap

    w = max(len(p.name) for p in PANELS.values())
    lines = []
    for p in PANELS.values():
        runs = f"{len(p.conditions)} x {p.realizations} x {p.games} games"
        lines.append(f"{p.name:{w}s}  {p.world}  {runs}")
        for what, text in (("conditions", " | ".join(p.conditions)), ("paper", p.reports)):
            lines += textwrap.wrap(
                text,
                width,
                initial_indent=f"{'':{w}s}  {what}: ",
                subsequent_indent=" " * (w + 4),
                break_on_hyphens=False,
            )
    return "\n".join(lines)

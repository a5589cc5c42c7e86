"""``biodream figure``: redraw a panel from its saved runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, command


def add_parser(sub) -> None:
    f = command(sub, "figure", "redraw a panel from its saved runs")
    f.add_argument("panel", help="panel name (see `biodream list`)")
    f.add_argument("dir", help="the --out directory of `biodream reproduce`")


def run(a: argparse.Namespace) -> int:
    from biodream.experiments.registry import get_panel

    get_panel(a.panel)  # a wrong name or folder is refused before torch is imported
    if not Path(a.dir).is_dir():
        raise UserError(f"{a.dir}: no such directory")
    from biodream.experiments.runner import redraw

    for p in redraw(a.panel, Path(a.dir)):
        print(p)
    return 0

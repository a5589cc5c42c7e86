"""``biodream dream``: a trained run's real and dreamed frames."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, command, nonneg, positive, set_threads


def add_parser(sub) -> None:
    d = command(
        sub,
        "dream",
        "watch a trained run dream: real vs dreamed frames",
        "Load the trained networks of RUN_DIR, play one real game, "
        "dream one episode from its start, write a PNG strip and a GIF.",
    )
    d.add_argument("run_dir", help="a run directory of `biodream train`")
    d.add_argument("--realization", type=nonneg, default=0, help="which realization")
    d.add_argument("--frames", type=positive, default=6, help="frames in the PNG strip")
    d.add_argument(
        "--from-step",
        type=nonneg,
        default=None,
        metavar="T",
        help="the strip shows consecutive steps T, T+1, ... of both rows (Fig 4B: --frames 3); "
        "default: frames spread over the whole dream",
    )
    d.add_argument("--out", default=None, help="output folder (default RUN_DIR/dream)")


def run(a: argparse.Namespace) -> int:
    if not Path(a.run_dir).is_dir():  # refused before torch is imported
        raise UserError(f"{a.run_dir}: no such run directory")
    from biodream.diagnostics.dream_viewer import watch_dream

    set_threads(None)
    out = Path(a.out) if a.out else None
    for p in watch_dream(Path(a.run_dir), out, a.realization, a.frames, from_step=a.from_step):
        print(p)
    return 0

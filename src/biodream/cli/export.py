"""``biodream export``: a trained run's modules as NIR graphs."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, command, nonneg, set_threads


def add_parser(sub) -> None:
    x = command(
        sub,
        "export",
        "export a trained run's modules (NIR graphs for neuromorphic tools)",
        "Write the agent and the world model of one realization as NIR graphs "
        "(agent.nir, model.nir); what NIR cannot express is in each graph's metadata and "
        "docs/interop.md.",
    )
    x.add_argument("run_dir", help="a run directory of `biodream train`")
    x.add_argument("--format", default="nir", help="export format: nir")
    x.add_argument("--realization", type=nonneg, default=0, help="which realization")
    x.add_argument("--out", default=None, help="output folder (default RUN_DIR/nir)")


def run(a: argparse.Namespace) -> int:
    from biodream.interop.nir_export import export_nir

    if a.format != "nir":
        raise UserError(f"unknown export format {a.format!r} (valid: nir)")
    set_threads(None)
    for p in export_nir(Path(a.run_dir), a.realization, Path(a.out) if a.out else None):
        print(p)
    return 0

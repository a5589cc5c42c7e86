"""``biodream stats``: the cost of a run (spikes, synaptic operations, memory, energy)."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import add_json_option, command


def add_parser(sub) -> None:
    s = command(
        sub,
        "stats",
        "cost of a run: spikes, synaptic operations, memory, energy estimate",
        "Spikes and synaptic operations per step and per game (awake, dream, "
        "planning) from metrics.csv and config.json, memory, and an energy estimate at "
        "23.6 pJ per SynOp (Loihi); prints a table and writes RUN_DIR/cost.json.",
    )
    s.add_argument("run_dir", help="a run directory of `biodream train`")
    s.add_argument("--out", default=None, help="JSON file to write (default RUN_DIR/cost.json)")
    add_json_option(s)


def run(a: argparse.Namespace) -> int:
    from biodream.interop.cost import write_report

    table, path = write_report(Path(a.run_dir), a.out)
    if a.json:
        print(path.read_text(), end="")
        return 0
    print(table)
    print(f"written: {path}")
    return 0

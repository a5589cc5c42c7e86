"""``biodream sweep``: one run per point of a parameter grid."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from biodream.cli.common import (
    UserError,
    add_backend_options,
    add_config_flags,
    add_run_options,
    check_device_option,
    command,
    n_jobs,
    set_threads,
    tensorboard_dir,
)
from biodream.core import config as C


def add_parser(sub) -> None:
    w = command(
        sub,
        "sweep",
        "train every point of a parameter grid",
        "Train one run per point of the cartesian product of the --grid values, "
        "into OUT/<key=value__...>/ (skipping points already done with the same config, "
        "resuming unfinished ones), then print each point's final reward (and write "
        "OUT/summary.csv).",
    )
    w.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=V1,V2",
        help="a parameter and its values, e.g. --grid model.lr_W=0.001,0.002 "
        "(repeatable: the cartesian product)",
    )
    add_config_flags(w, "--realizations", "--games")
    w.add_argument("--out", default="runs/sweep", help="directory of the sweep's runs")
    add_backend_options(w)
    add_run_options(w, "no progress bars")


def run(a: argparse.Namespace) -> int:
    from biodream.experiments.sweep import parse_grid, run_sweep
    from biodream.worlds import WORLDS

    grid = parse_grid(a.grid)
    set_threads(a.threads)
    if a.world and a.world not in WORLDS and not a.world.startswith("gym:"):
        raise UserError(f"unknown world {a.world!r} (valid: {', '.join(WORLDS)})")
    check_device_option(a)
    t0 = time.time()
    table = run_sweep(
        grid,
        Path(a.out),
        preset=C.DEFAULT_PRESET if a.preset is None else a.preset,
        overrides=a.overrides,
        jobs=n_jobs(a),
        progress=not a.no_progress,
        backend=a.backend,
        address=a.address,
        tensorboard=tensorboard_dir(a),
        world=a.world,
        realizations=a.realizations,
        games=a.games,
        seed=a.seed,
        device=a.device,
        dtype=a.dtype,
    )
    print(table)
    print(f"sweep: done in {time.time() - t0:.0f} s; runs and summary.csv in {a.out}")
    return 0

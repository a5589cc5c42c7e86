"""``biodream diagnose``: what a dream teaches (and ``--counterfactual``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, command, positive, set_threads


def add_parser(sub) -> None:
    dg = command(
        sub,
        "diagnose",
        "what a dream teaches: model horizon, dream reward, gradient alignment",
        "Load the trained networks of RUN_DIR and, with learning off, play fresh "
        "real games, dreams of each start (random, start, real) and plans (n_fut 1, 4, 8): "
        "writes horizon.csv, dreams.csv, alignment.csv and diagnose.png to RUN_DIR/diagnose.",
    )
    dg.add_argument("run_dir", help="a run directory of `biodream train`")
    dg.add_argument(
        "--games", type=positive, default=None,
        help="real games per realization (default 100; 10 with --counterfactual)",
    )  # fmt: skip
    dg.add_argument("--horizon", type=positive, default=50, help="open-loop steps k")
    dg.add_argument(
        "--plans", default="1,4,8", help="planning horizons n_fut to compare (comma-separated)"
    )
    dg.add_argument("--out", default=None, help="output folder (default RUN_DIR/diagnose)")
    dg.add_argument(
        "--counterfactual",
        action="store_true",
        help="instead: what the model knows of the counterfactual: from real states "
        "of fresh games (emulator cloned), each action then the policy for k steps in the "
        "emulator and in the model; writes counterfactual.csv/.npz (--games default 10)",
    )
    dg.add_argument(
        "--ks", default="1,5,10,20", help="--counterfactual: policy steps k after the action"
    )
    dg.add_argument(
        "--every", type=positive, default=10, help="--counterfactual: a start every N agent steps"
    )
    dg.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(a: argparse.Namespace) -> int:
    from biodream.diagnostics.dream_effect import diagnose

    set_threads(None)
    if not Path(a.run_dir).is_dir():
        raise UserError(f"{a.run_dir}: no such run directory")
    try:
        plans = tuple(int(x) for x in a.plans.split(",") if x.strip())
    except ValueError:
        raise UserError(f"--plans {a.plans!r}: expected integers, e.g. 1,4,8") from None
    if any(n < 1 for n in plans):
        raise UserError(f"--plans {a.plans!r}: every n_fut must be at least 1")
    out = Path(a.out) if a.out else None
    if a.counterfactual:
        from biodream.diagnostics.counterfactual import counterfactual

        try:
            ks = tuple(int(x) for x in a.ks.split(",") if x.strip())
        except ValueError:
            raise UserError(f"--ks {a.ks!r}: expected integers, e.g. 1,5,10,20") from None
        games = a.games if a.games is not None else 10
        for p in counterfactual(
            Path(a.run_dir), out, games, ks, a.every, progress=not a.no_progress
        ):
            print(p)
        return 0
    games = a.games if a.games is not None else 100
    for p in diagnose(
        Path(a.run_dir), out, games, a.horizon, plans=plans, progress=not a.no_progress
    ):
        print(p)
    return 0

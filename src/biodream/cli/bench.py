"""``biodream bench``: where the time goes."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, check_device, command, positive
from biodream.core import config as C
from biodream.run.safe_io import write_text


def add_parser(sub) -> None:
    b = command(sub, "bench", "measure where the time goes")
    b.add_argument("--world", default="pong-ram", help="world to time")
    b.add_argument("--batches", default="1,10", help="batch sizes B to time, comma-separated")
    b.add_argument("--games", type=positive, default=3, help="games timed per measurement")
    b.add_argument("--large", default="2000,4000", help="large N to time (empty: none)")
    b.add_argument("--device", default="cpu", help="torch device")
    b.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    b.add_argument("--threads", type=positive, default=1, help="torch CPU threads")
    b.add_argument("--out", default=None, help="also write the report to this file")
    b.add_argument(
        "--trend",
        metavar="RUN_DIR",
        default=None,
        help="instead: a run's time per game as it ran (timing.json) and, measured now, "
        "game 100 from fresh weights against the state of its checkpoint",
    )


def run(a: argparse.Namespace) -> int:
    from biodream.diagnostics.bench import run_bench

    def ints(text: str, what: str) -> tuple[int, ...]:
        try:
            vals = tuple(int(x) for x in text.split(",") if x.strip())
        except ValueError:
            raise UserError(f"--{what}: expected integers like 1,10 (got {text!r})") from None
        if any(v < 1 for v in vals):
            raise UserError(f"--{what}: values must be >= 1")
        return vals

    if a.trend is not None:
        from biodream.diagnostics.bench import format_trend

        report = format_trend(Path(a.trend), a.games * 2)
        print(report)
        if a.out:
            write_text(Path(a.out), report + "\n")
        return 0
    check_device(C.resolve(device=a.device))
    report = run_bench(
        world=a.world,
        batches=ints(a.batches, "batches") or (1,),
        games=a.games,
        device=a.device,
        dtype=a.dtype,
        large=ints(a.large, "large"),
        threads=a.threads,
    )
    if a.out:
        write_text(Path(a.out), report + "\n")
    return 0

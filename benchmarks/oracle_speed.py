"""Seconds per realization-game of the numpy float64 oracle (``tests/oracle.py``, a literal
per-equation reading of SPEC §2-5 for one realization) against the library on the same
game, Pong from RAM, agent learning on, no dreams::

    python benchmarks/oracle_speed.py [--world pong-ram] [--batch 10]

The oracle replays a recorded game of a one-realization run; the library's time is that of
the same training at B = 1 and at B = ``--batch`` realizations, per realization-game
(start-up not counted).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracle import replay_game  # noqa: E402

from biodream import resolve, train  # noqa: E402

SETTINGS = ["agent.start_learn=0", "phases.n_dreams=0"]


def library_time(world: str, B: int, games: int, tmp: Path) -> float:
    """Seconds per realization-game of ``biodream.train`` (float64, no dreams): the time of
    1 + ``games`` games less that of 1 game, so that start-up is not counted."""

    def timed(n: int) -> float:
        cfg = resolve("authors", SETTINGS, world=world, realizations=B, games=n, dtype="float64")
        t = time.perf_counter()
        train(cfg, tmp / f"lib-{B}-{n}", progress=False)
        return time.perf_counter() - t

    return (timed(1 + games) - timed(1)) / (B * games)


def oracle_time(world: str, tmp: Path) -> float:
    """Seconds of the oracle's replay of one recorded game of one realization."""
    cfg = resolve(
        "authors", SETTINGS, world=world, realizations=1, games=1, dtype="float64", record=[0]
    )
    run = train(cfg, tmp / "rec", progress=False).path
    rec = dict(np.load(run / "records" / "game_0.npz"))
    cfgd = json.loads((run / "config.json").read_text())
    t = time.perf_counter()
    replay_game(cfgd, rec, 0, None, True, True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="pong-ram")
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--games", type=int, default=4)
    a = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        t_or = oracle_time(a.world, tmp)
        print(f"{a.world}: numpy float64 oracle {t_or * 1e3:.0f} ms per game")
        for B in sorted({1, a.batch}):
            ours = library_time(a.world, B, a.games, tmp)
            ms, x = ours * 1e3, t_or / ours
            print(f"  library B={B}: {ms:.1f} ms per realization-game -> {x:.1f}x")


if __name__ == "__main__":
    main()

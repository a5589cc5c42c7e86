"""Time per game over a long run in one process, with what could grow alongside it.

Prints, every 25 games (``--every``), the mean and minimum seconds per batch-game, the peak
RSS and the number of Python objects (Pong from RAM, authors preset, B = 10, one torch
thread)::

    python benchmarks/over_a_run.py --games 600 phases.n_dreams=1

Games before ``agent.start_learn`` (50) have no agent learning and no dreams: they are cheaper.
"""

from __future__ import annotations

import argparse
import gc
import resource
import time

import torch

from biodream.core.config import resolve
from biodream.run.training import build_run, play_game


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--games", type=int, default=600)
    ap.add_argument("--B", type=int, default=10)
    ap.add_argument("--every", type=int, default=25, help="games per printed block")
    ap.add_argument("overrides", nargs="*", help="--set style key=value")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = resolve("authors", a.overrides, world="pong-ram", realizations=a.B, games=a.games)
    system, hooks = build_run(cfg)
    ts: list[float] = []
    for g in range(a.games):
        t = time.perf_counter()
        play_game(system, hooks, g)
        ts.append(time.perf_counter() - t)
        if (g + 1) % a.every == 0:
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            blk = ts[-a.every :]
            print(
                f"games {g + 1 - a.every:4d}-{g:4d}: {sum(blk) / a.every:.3f} s/game  "
                f"min {min(blk):.3f}  "
                f"maxrss {rss:.0f} MB  gc objects {len(gc.get_objects())}",
                flush=True,
            )


if __name__ == "__main__":
    main()

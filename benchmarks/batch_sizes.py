"""Seconds per realization-game at several batch sizes B in one process (one dream/game)::

python benchmarks/batch_sizes.py --batches 10,15,30,10 --games 4
"""

from __future__ import annotations

import argparse

import torch

from biodream.diagnostics.bench import time_per_game


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="10,15,30,10")
    ap.add_argument("--games", type=int, default=4)
    a = ap.parse_args()
    torch.set_num_threads(1)
    for B in (int(x) for x in a.batches.split(",")):
        t = time_per_game("pong-ram", B, ["phases.n_dreams=1"], a.games, "cpu", "float32")
        print(f"B = {B:3d}: {t * 1e3:.1f} ms per realization-game", flush=True)


if __name__ == "__main__":
    main()

"""Which parallel layout (processes x torch threads x batch B) trains fastest on this machine.

Runs the full loop of ``biodream bench`` (Pong from RAM, N = 500, one dream per game, agent
learning on) in several layouts at once and prints realization-games per second for each,
so the choice behind ``reproduce``'s default (one process per training, one torch thread,
the condition's realizations as the batch) can be checked on any machine::

    python benchmarks/layout.py                 # B = 10, 3 timed games per process
    python benchmarks/layout.py --B 10 --games 5 --layouts 1x1,1x2,2x1,2x2

A layout ``PxT`` is P processes side by side, each with T torch threads and its own batch of
B realizations (as P conditions of a panel would run).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time


def _worker(B: int, games: int, threads: int, start, out) -> None:
    import torch

    from biodream.diagnostics.bench import time_per_game

    torch.set_num_threads(threads)
    time_per_game("pong-ram", B, ["phases.n_dreams=1"], 1, "cpu", "float32")  # compile, warm
    start.wait()
    out.put(time_per_game("pong-ram", B, ["phases.n_dreams=1"], games, "cpu", "float32"))


def measure(P: int, T: int, B: int, games: int) -> list[float]:
    """Seconds per realization-game of each of P processes running side by side."""
    ctx = mp.get_context("spawn")
    start, out = ctx.Barrier(P), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(B, games, T, start, out)) for _ in range(P)]
    for p in procs:
        p.start()
    res = [out.get() for _ in procs]
    for p in procs:
        p.join()
    return res


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        """Bad input: one line and exit code 2, no usage block."""
        self.exit(2, f"layout.py: {message}\n")


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: want a positive integer")
    return int(text)


def _layouts(text: str) -> list[tuple[int, int]]:
    """``1x1,2x1`` → [(1, 1), (2, 1)]; a clear argparse error otherwise."""
    try:
        out = [tuple(int(x) for x in lay.lower().split("x")) for lay in text.split(",")]
    except ValueError:
        out = []
    if not out or any(len(lay) != 2 or min(lay) < 1 for lay in out):
        raise argparse.ArgumentTypeError(f"{text!r}: want PxT[,PxT...], e.g. 1x1,2x1")
    return out


def main() -> None:
    ap = _Parser(description=__doc__.splitlines()[0])
    add = ap.add_argument
    add("--B", type=_positive, default=10, help="realizations per process (default 10)")
    add("--games", type=_positive, default=3, help="timed games per process (default 3)")
    add("--layouts", type=_layouts, default="1x1,1x2,2x1", help="PxT list (default 1x1,1x2,2x1)")
    a = ap.parse_args()
    print(f"{os.cpu_count()} cores; B = {a.B}; one dream per game; {a.games} timed games")
    print(f"{'layout':>8} {'ms per realization-game (each process)':>40} {'games/s':>9}")
    base = None
    for P, T in a.layouts:
        lay = f"{P}x{T}"
        t0 = time.perf_counter()
        per = measure(P, T, a.B, a.games)
        rate = sum(1 / s for s in per)
        base = base or rate
        each = ", ".join(f"{s * 1e3:.1f}" for s in per)
        took = time.perf_counter() - t0
        print(f"{lay:>8} {each:>40} {rate:>9.1f}  ({rate / base:.2f}x, {took:.0f} s)")


if __name__ == "__main__":
    main()

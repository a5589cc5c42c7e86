"""Seconds of a game's branched dreams with the model's warm-up read from one pass per game
(``branch.model_warmup``) against stepping it again in every branch, alternated in one
process on the same trained-for-a-while system (ceiling-confirm's "10 short dreams of 5")::

python benchmarks/branch_warmup.py --games 30 --rounds 4
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from biodream.experiments.panels import condition_config
from biodream.experiments.registry import get_panel
from biodream.run import training
from biodream.variants import branch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--condition", default="10 short dreams of 5")
    ap.add_argument("--realizations", type=int, default=5)
    ap.add_argument("--games", type=int, default=30, help="awake games first (no dreams)")
    ap.add_argument("--rounds", type=int, default=4)
    a = ap.parse_args()
    torch.set_num_threads(1)
    p = get_panel("ceiling-confirm")
    cfg = condition_config(p, a.condition, realizations=a.realizations, games=a.games + 1,
                           extra_overrides=[f"agent.start_learn={a.games}"])  # fmt: skip
    system, hooks = training.build_run(cfg)
    for g in range(a.games):  # before start_learn: no dream, the model learns
        training.play_game(system, hooks, g)
    res, _ = training.play_game(system, hooks, a.games)
    carry = res.carry
    times: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(a.rounds):
        for cached in (False, True):
            branch.WARMUP_CACHE = cached
            branch._WARM.clear()
            ret = np.zeros(cfg.realizations)
            t = time.process_time()
            hooks.dream_more(system, a.games, carry, res, ret)
            times[cached].append(time.process_time() - t)
    n = cfg.phases.dream_branch
    for cached in (False, True):
        best = min(times[cached])
        name = "one pass per game" if cached else "every branch    "
        print(f"model warm-up {name}: {best:.3f} s CPU for {n} branched dreams of "
              f"B = {cfg.realizations} (best of {a.rounds}; all: "
              f"{', '.join(f'{x:.3f}' for x in times[cached])})")  # fmt: skip
    print(f"ratio: {min(times[True]) / min(times[False]):.2f}")


if __name__ == "__main__":
    main()

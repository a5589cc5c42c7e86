"""Train from Python and plot the learning curve: the API a notebook uses (docs/api.md).

    python examples/train_and_plot.py                      # full size: 2 x 300 games
    python examples/train_and_plot.py --games 20 --preset debug --out runs/example-tiny

Shows: ``biodream.resolve`` (a validated config: preset, fields, ``--set``-style
overrides), ``biodream.train`` (the same training as ``biodream train``; a finished run is
not trained again), the run's metrics as arrays and its ``reward.png``. The default is the
setting of ``make run`` (``biodream.core.config.MAIN_SETTING``, the preset ``main``: Pong from
RAM, population-coded inputs, fixed recurrent weights, one dream per game, the optimizer
bookkeeping it was measured with) on the preset given (default ``authors``, which with it
is ``main``), at 2 realizations x 300 games: about 0.13 s of one core per
realization-game (1287 s for 10 x 1000 games in docs/results/dream-readouts/
population-code-fixed-w-dreaming/timing.json), so about 1.5 min on a free core.
"""

from __future__ import annotations

import argparse

import numpy as np

import biodream
from biodream.core.config import MAIN_SETTING  # the setting of `make run`, written once


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="pong-ram")
    ap.add_argument("--preset", default="authors")
    ap.add_argument("--realizations", "-B", type=int, default=2)
    ap.add_argument("--games", type=int, default=300)
    ap.add_argument("--out", default="runs/example-api")
    a = ap.parse_args()

    cfg = biodream.resolve(
        a.preset,
        updates=MAIN_SETTING,
        world=a.world,
        realizations=a.realizations,
        games=a.games,
    )
    run = biodream.train(cfg, a.out)  # also draws reward.png
    reward = run.metrics.reward  # (realizations, games)
    k = max(1, min(50, reward.shape[1] // 4))
    print(f"run {run.path}: {reward.shape[0]} realizations x {reward.shape[1]} games")
    print(f"mean reward, first {k} games {reward[:, :k].mean():+.3f}, "
          f"last {k} games {reward[:, -k:].mean():+.3f}")  # fmt: skip
    x, y = run.block_means(k)
    print("block means (mean over realizations):", np.round(y.mean(0), 2).tolist())
    print(f"figure: {run.plot()}")


if __name__ == "__main__":
    main()

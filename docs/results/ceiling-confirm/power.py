"""The power the ceiling confirmation had for a 0.2 AUC shift, from its committed records
(descriptive; written after the verdict, not part of it).

    python docs/results/ceiling-confirm/power.py > docs/results/ceiling-confirm/power.txt

The per-realization AUC from game 50 of each condition (30 realizations), their sd, and
the simulated power of the primary test (one-sided Mann-Whitney, 30 against 30, at Holm's
first-step level 0.05 / 2 over the two primary pairs) for a true shift of 0.2 with normal
AUCs of the pooled sd of the ceiling and its two controls.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats

HERE = Path(__file__).resolve().parent
CONDITIONS = {
    "(b) 10 equal updates": "b-10-equal-updates",
    "(c) best learner: lr x4, 1 replays": "c-best-learner-lr-x4-1-replays",
    "ceiling: emulator dynamics, true reward": "ceiling-emulator-dynamics-true-reward",
}
SHIFT, LEVEL, DRAWS = 0.2, 0.05 / 2, 4000


def power(n: int, sd: float, rng: np.random.Generator) -> float:
    hits = 0
    for _ in range(DRAWS):
        a, b = rng.normal(SHIFT, sd, n), rng.normal(0.0, sd, n)
        hits += mannwhitneyu(a, b, alternative="greater").pvalue < LEVEL
    return hits / DRAWS


def main() -> None:
    sds = {}
    print("AUC from game 50 per realization: sd over the realizations (n)")
    for label, folder in CONDITIONS.items():
        a = stats.auc(stats.load_metrics(HERE / folder), first_game=50)
        sds[label] = float(a.std(ddof=1))
        print(f"  {label:42s} sd {sds[label]:.3f} (n = {len(a)})")
    pooled = math.sqrt(np.mean([s**2 for s in sds.values()]))
    n = len(a)
    rng = np.random.default_rng(0)
    p = power(n, pooled, rng)
    print(f"pooled sd {pooled:.3f}; one-sided Mann-Whitney, {n} vs {n}, level {LEVEL}, "
          f"shift {SHIFT}, normal AUCs, {DRAWS} draws: power {p:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()

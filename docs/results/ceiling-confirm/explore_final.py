"""Exploratory, not pre-registered (written after the verdict was read): is the ceiling's
higher final reward more than noise?

    python docs/results/ceiling-confirm/explore_final.py > explore_final.txt

The protocol's final reward (each realization's mean reward over its last 250 games) is a
descriptive secondary endpoint; this tests the ceiling against each of the other three
conditions on it, two-sided Mann-Whitney, Holm over these three pairs, Hodges-Lehmann shift
with its exact 95 % interval. It changes nothing of the verdict, which is on the AUC.
"""

from __future__ import annotations

import sys
from pathlib import Path

from biodream import stats

ROOT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent
CEILING = "ceiling-emulator-dynamics-true-reward"
OTHERS = ["c-best-learner-lr-x4-1-replays", "b-10-equal-updates", "10-short-dreams-of-5"]


def final(name: str):
    return stats.final_reward(stats.load_metrics(ROOT / name))


def main() -> None:
    top = final(CEILING)
    rows, p = [], {}
    for name in OTHERS:
        other = final(name)
        p[name] = stats.mann_whitney(top, other)
        rows.append((name, other, stats.hodges_lehmann(top, other)))
    holm = stats.holm(p)
    m, s = stats.mean_sem(top)
    print(f"final reward (last 250 games), {CEILING}: {m:+.3f} ± {s:.3f} (R = {top.size})")
    for name, other, (hl, lo, hi) in rows:
        m, s = stats.mean_sem(other)
        print(f"  vs {name:32s} {m:+.3f} ± {s:.3f}  shift {top.mean() - other.mean():+.3f}  "
              f"HL {hl:+.3f} [{lo:+.3f}, {hi:+.3f}]  p (two-sided) {p[name]:.3g}  "
              f"Holm {holm[name]:.3g}")  # fmt: skip
    print("(exploratory, not pre-registered; Holm over these 3 pairs)")


if __name__ == "__main__":
    main()

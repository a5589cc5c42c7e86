"""Issue 25's ceiling screening (docs/results/ceiling-confirm/PROTOCOL.md), descriptive.

Every condition present here is cut to the games all of them have (an unfinished run is
compared on its first G games only, and says so). Per condition: the AUC from game 50
(mean of the 50-game block means; mean ± s.e.m. over the 10 realizations), the last 250
of those games, the block means at a few games, and the emulator steps per game of the
ceiling's dreams. Then each pair of the screening (every condition against (a), each
ceiling against the learned model's dreams), the ceiling against (b), and the ceilings, the
learned model's dreams and (b) against (c), the learner sweep's best cell: the shift of the
mean AUC, the Hodges-Lehmann shift with its exact 95 % interval and the two-sided
Mann-Whitney p (no correction: the screening is descriptive, it chooses; the test is the
confirmation's).

    python docs/results/ceiling-screening/summary.py > docs/results/ceiling-screening/summary.txt
"""

import csv
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats

HERE = Path(__file__).parent
CONDITIONS = {
    "(a) no model use": "a-no-model-use",
    "(b) 10 equal updates": "b-10-equal-updates",
    "10 short dreams of 5 (learned model)": "10-short-dreams-of-5",
    "ceiling: emulator dynamics, model reward": "ceiling-emulator-dynamics-model-reward",
    "ceiling: model dynamics, true reward": "ceiling-model-dynamics-true-reward",
    "ceiling: emulator dynamics, true reward": "ceiling-emulator-dynamics-true-reward",
    # control (c), the learner sweep's best cell (docs/results/learner-sweep/choose_c.txt)
    "(c) best learner: lr x4, 1 replays": "../learner-sweep/lr-x4-1-replays",
}
MARKS = (100, 250, 500, 750, 1000)


def cut(m: stats.RunMetrics, games: int) -> stats.RunMetrics:
    cols = {k: v[:, :games] for k, v in m.columns.items()}
    return stats.RunMetrics(m.realization, m.game[:games], cols)


def sim_steps(d: Path) -> str:
    with open(d / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "dream_sim_steps" not in rows[0]:
        return "none"
    s = np.array([float(r["dream_sim_steps"]) for r in rows if r.get("dream_sim_steps")])
    return f"{s.mean():.1f} per game and realization (mean over all games)"


runs = {k: stats.load_metrics(HERE / d) for k, d in CONDITIONS.items() if (HERE / d).exists()}
g = min(m.n_games for m in runs.values())
print(
    f"{len(runs)} conditions, 10 realizations each (0-9); compared on games 0-{g - 1}"
    + ("" if g == 1000 else " (UNFINISHED: the protocol has 1000)")
)
for label, m in runs.items():
    print(f"  {label}: {m.n_games} games run")
print()
runs = {k: cut(m, g) for k, m in runs.items()}
aucs = {k: stats.auc(m, first_game=50) for k, m in runs.items()}
for label, m in runs.items():
    mean, sem = stats.mean_sem(aucs[label])
    fin = stats.final_reward(m)
    y = stats.block_curve(m)[1].mean(axis=0)
    marks = "  ".join(f"{k}: {y[k // stats.BLOCK - 1]:+.2f}" for k in MARKS if k <= g)
    print(f"{label}")
    print(
        f"  AUC from game 50 {mean:+.3f} ± {sem:.3f}; last 250 games "
        f"{fin.mean():+.3f} ± {stats.mean_sem(fin)[1]:.3f}"
    )
    print(f"  block means (game)  {marks}")
    print("  per-realization AUC  " + " ".join(f"{v:+.2f}" for v in aucs[label]))
    print(f"  emulator steps of its dreams: {sim_steps(HERE / CONDITIONS[label])}")
print()
ref = "10 short dreams of 5 (learned model)"
C = "(c) best learner: lr x4, 1 replays"
pairs = [(k, "(a) no model use") for k in runs if k not in ("(a) no model use", C)]
pairs += [(k, ref) for k in runs if k.startswith("ceiling")]
pairs += [(k, "(b) 10 equal updates") for k in runs if k.startswith("ceiling") or k == ref]
pairs += [(k, C) for k in runs if k.startswith("ceiling") or k in (ref, "(b) 10 equal updates")]
print(f"{'pair (A vs B)':82s} mean shift   HL [95 % CI]               p (two-sided)")
for a, b in pairs:
    if a not in runs or b not in runs:
        continue
    hl, lo, hi = stats.hodges_lehmann(aucs[a], aucs[b])
    p = mannwhitneyu(aucs[a], aucs[b], alternative="two-sided").pvalue
    shift = aucs[a].mean() - aucs[b].mean()
    print(f"{a + ' vs ' + b:82s} {shift:+.3f}      {hl:+.3f} [{lo:+.3f}, {hi:+.3f}]   {p:.3f}")

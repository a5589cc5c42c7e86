"""Issue 25's learner sweep: the whole grid and the protocol's choice of control (c).

docs/results/ceiling-confirm/PROTOCOL.md, "Selection": (c) is the sweep cell with the
largest mean screening AUC (each realization's mean of the 50-game block means from game
50; 10 realizations, 0-9, x 1000 games); ties, equal to 3 decimals: fewer replay updates,
then the lower learning rate. Prints, per cell, the AUC (mean ± s.e.m.), the final reward
(last 250 games) and how many realizations' block mean reached 0, then the grid of mean
AUCs and the choice. Exits 1 (and chooses nothing) unless all 16 cells hold 10 x 1000
games.

    python docs/results/learner-sweep/choose_c.py > docs/results/learner-sweep/choose_c.txt
"""

from __future__ import annotations

import sys
from pathlib import Path

from biodream import stats
from biodream.panels import LR_FACTORS, REPLAYS, condition_dirs, get_panel

HERE = Path(__file__).resolve().parent
FIRST_GAME = 50


def main(root: Path = HERE) -> int:
    panel = get_panel("learner-sweep")
    dirs = condition_dirs(panel, root)
    grid = panel.extra["grid"]
    missing = [label for label, d in dirs.items() if not (d / "DONE").exists()]
    if missing:
        print(f"{len(missing)} of {len(dirs)} cells not finished: {', '.join(missing)}")
        return 1
    runs = {label: stats.load_metrics(d) for label, d in dirs.items()}
    short = [k for k, m in runs.items() if m.n_games < 1000 or len(m.realization) < 10]
    if short:
        print(f"cells without 10 x 1000 games: {', '.join(short)}")
        return 1
    aucs = {k: stats.auc(m, first_game=FIRST_GAME) for k, m in runs.items()}
    print("Learner sweep (no model use; realizations 0-9 x 1000 games, Pong RAM, authors)")
    print(f"AUC: each realization's mean of the 50-game block means from game {FIRST_GAME}\n")
    print(f"{'cell':22s} AUC (mean ± s.e.m.)   final reward (last 250)   block mean >= 0")
    for label, m in runs.items():
        mean, sem = stats.mean_sem(aucs[label])
        fin = stats.final_reward(m)
        reached = int((stats.block_curve(m)[1] >= 0).any(axis=1).sum())
        print(
            f"{label:22s} {mean:+.3f} ± {sem:.3f}        "
            f"{fin.mean():+.3f} ± {stats.mean_sem(fin)[1]:.3f}          {reached}/10"
        )
    print("\nmean AUC (rows: agent Adam lr x preset; columns: replay updates per game)")
    print("        " + "".join(f"{n:>9d}" for n in REPLAYS))
    cell = {tuple(grid[k]): k for k in runs}
    for f in LR_FACTORS:
        row = "".join(f"{aucs[cell[(f, n)]].mean():+9.3f}" for n in REPLAYS)
        print(f"lr x{f:<4g}{row}")
    # the protocol's rule: largest mean AUC to 3 decimals; ties: fewer replays, lower lr
    best = max(runs, key=lambda k: (round(float(aucs[k].mean()), 3), -grid[k][1], -grid[k][0]))
    f, n = grid[best]
    mean = aucs[best].mean()
    print(
        f"\n(c), the best tuned learner without a model: {best} (the largest mean AUC, {mean:+.3f})"
    )
    print("   options: " + " ".join(panel.conditions[best]))
    if (f, n) == (1.0, 10):
        print("   it is (b), 10 equal updates: the confirmation runs it once")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE))

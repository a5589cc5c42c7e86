"""The `dynapse` screening's finished conditions (issue 26 §2), descriptive, beside the
pre-registered report (docs/results/dynapse-confirm/screening.py → ../screening.txt).

Per condition and realization: the 40-block AUC (the follow-up's endpoint: the mean of the
40 50-game block means), the last block (games 1950-1999), whether a block mean reaches 0,
the blocks at the floor (a block mean of -2: the opponent scores every point) and the first
of them, and the policy entropy of games 0-49 (nats; uniform ln 3 = 1.10).

    python docs/results/dynapse/screening/summary.py > docs/results/dynapse/screening/summary.txt
"""

from pathlib import Path

import numpy as np

from biodream import stats

HERE = Path(__file__).parent
FLOOR = -1.99

for d in sorted(p for p in HERE.iterdir() if (p / "DONE").exists()):
    m = stats.load_metrics(d)
    y = stats.block_curve(m)[1]  # (R, 40) block means
    entropy = m.columns["entropy"][:, :50].mean(axis=1)
    auc, last = y.mean(axis=1), y[:, -1]
    print(f"{d.name}: {len(auc)} realizations x {m.n_games} games")
    print(f"  40-block AUC {auc.mean():+.3f} ± {stats.mean_sem(auc)[1]:.3f}")
    print(f"  last block {last.mean():+.3f} ± {stats.mean_sem(last)[1]:.3f}")
    print(f"  realizations reaching a block mean >= 0: {(y.max(axis=1) >= 0).sum()}/{len(auc)}")
    print("  r   AUC40   last   floor blocks  first floor block  entropy g0-49")
    for r in range(len(auc)):
        at = np.flatnonzero(y[r] <= FLOOR)
        first = f"{at[0]:d} (game {50 * at[0]})" if at.size else "-"
        print(
            f"  {m.realization[r]:<3d} {auc[r]:+.2f}   {last[r]:+.2f}  {at.size:>12d}  "
            f"{first:>17s}  {entropy[r]:.3f}"
        )

"""Every Fig 4A number of docs/results.md that stats.txt / contrasts.txt do not print:
the no-dreaming AUC from game 50, per-realization AUCs and final rewards, their spread, the
two-sided Mann-Whitney on the final reward, and each realization's lowest 50-game block mean;
the same for the equal-updates control (no dreaming, 1 equal update; its ten part<k>/ runs).

    python docs/results/fig4a/endpoints.py > docs/results/fig4a/endpoints.txt
"""

from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats

HERE = Path(__file__).parent
NAMES = ("no-dreaming", "dreaming", "no-dreaming-1-equal-update")
runs = {k: stats.load_metrics(HERE / k) for k in NAMES}
final = {}
for name, m in runs.items():
    a, f = stats.auc(m, first_game=50), stats.final_reward(m)
    final[name] = f
    mean, sem = stats.mean_sem(a)
    lowest = stats.block_curve(m)[1].min(axis=1)
    print(f"{name}: AUC from game 50 {mean:.3f} ± {sem:.3f} (s.d. {a.std(ddof=1):.2f})")
    print(f"  AUC per realization, sorted: {np.round(np.sort(a), 2).tolist()}")
    print(f"  final reward per realization, sorted: {np.round(np.sort(f), 2).tolist()}")
    print(f"  lowest 50-game block mean per realization: {np.round(lowest, 2).tolist()}")
p = mannwhitneyu(final["dreaming"], final["no-dreaming"], alternative="two-sided").pvalue
print(f"final reward, dreaming vs no dreaming: two-sided Mann-Whitney p = {p:.3f}")
EQUAL = "no-dreaming-1-equal-update"
for other in ("dreaming", "no-dreaming"):
    p = mannwhitneyu(final[EQUAL], final[other], alternative="two-sided").pvalue
    name = other.replace("-", " ")
    print(f"final reward, 1 equal update vs {name}: two-sided Mann-Whitney p = {p:.3f}")

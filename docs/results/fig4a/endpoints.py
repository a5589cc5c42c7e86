"""Every Fig 4A number of docs/results.md that stats.txt / contrasts.txt do not print:
the no-dreaming AUC from game 50, per-realization AUCs and final rewards, their spread, the
two-sided Mann-Whitney on the final reward, and each realization's lowest 50-game block mean;
the same for the equal-updates control (no dreaming, 1 equal update; its part<k>/ runs) and
for each planning condition that has all 10 realizations (its part<k>/ runs merged).

    python docs/results/fig4a/endpoints.py > docs/results/fig4a/endpoints.txt
"""

from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats

HERE = Path(__file__).parent
NAMES = ("no-dreaming", "dreaming", "no-dreaming-1-equal-update")
PLANNING = ("planning-n-fut-1", "planning-n-fut-8")
runs = {k: stats.load_metrics(HERE / k) for k in NAMES}
aucs = {}
for k in PLANNING:  # a planning condition only once its parts hold all 10 realizations
    if (HERE / k).exists() and stats.load_metrics(HERE / k).n_realizations == 10:
        runs[k] = stats.load_metrics(HERE / k)
final = {}
for name, m in runs.items():
    a, f = stats.auc(m, first_game=50), stats.final_reward(m)
    final[name], aucs[name] = f, a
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
for name in (k for k in PLANNING if k in runs):
    for other in ("no-dreaming", "dreaming", EQUAL):
        hl, lo, hi = stats.hodges_lehmann(aucs[name], aucs[other])
        p = mannwhitneyu(aucs[name], aucs[other], alternative="two-sided").pvalue
        print(
            f"AUC, {name.replace('-', ' ')} vs {other.replace('-', ' ')}: HL {hl:+.3f} "
            f"[{lo:+.3f}, {hi:+.3f}], two-sided Mann-Whitney p = {p:.3f}"
        )
        p = mannwhitneyu(final[name], final[other], alternative="two-sided").pvalue
        print(
            f"final reward, {name.replace('-', ' ')} vs {other.replace('-', ' ')}: "
            f"two-sided Mann-Whitney p = {p:.3f}"
        )

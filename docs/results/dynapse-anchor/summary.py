"""The DYNAP-SE follow-up's own result (issue 26 §2), recomputed from auc.csv.

auc.csv holds, per condition and repetition k = 0..9, the mean of the 40 50-game block means
of `results/rewards_<k>if_dream_<d>.npy` in blakeyy/neuromorphic_dreaming @ eb0b025
(docs/anchors/dynapse-protocol.md §3; rounded to 3 decimals there, so the means below may
differ from the unrounded ones in the last digit). Those are the follow-up's on-chip runs,
not biodream's.

    python docs/results/dynapse-anchor/summary.py > docs/results/dynapse-anchor/summary.txt
"""

import csv
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

rows = list(csv.DictReader(open(Path(__file__).with_name("auc.csv"), newline="")))
auc = {c: np.array([float(r["auc"]) for r in rows if r["condition"] == c]) for c in
       ("dreaming", "no dreaming")}  # fmt: skip
for c, a in auc.items():
    print(f"{c:12s} AUC {a.mean():+.3f} ± {a.std(ddof=1) / np.sqrt(len(a)):.3f} (n = {len(a)})")
two = mannwhitneyu(auc["dreaming"], auc["no dreaming"], alternative="two-sided")
one = mannwhitneyu(auc["dreaming"], auc["no dreaming"], alternative="greater")
print(
    f"Mann-Whitney U = {two.statistic:.0f}, two-sided p = {two.pvalue:.4f}, "
    f"one-sided (dreaming > no dreaming) p = {one.pvalue:.4f}"
)

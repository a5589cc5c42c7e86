"""The DYNAP-SE follow-up's own result (issue 26 §2), recomputed from auc.csv and blocks.csv.

auc.csv holds, per condition and repetition k = 0..9, the mean of the 40 50-game block means
of `results/rewards_<k>if_dream_<d>.npy` in blakeyy/neuromorphic_dreaming @ eb0b025
(docs/anchors/dynapse-protocol.md §3; rounded to 3 decimals there, so the means below may
differ from the unrounded ones in the last digit). Those are the follow-up's on-chip runs,
not biodream's. blocks.csv holds those 40 block means themselves (block j = 1..39: games
50(j-1)+1 .. 50j; block 40: games 1950-1999), copied from the same files: the first block
(before learning starts, game > 50) is what `--preset dynapse`'s calibration matches
(docs/results/dynapse/calibration/), the last block the final reward.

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

blocks = list(csv.DictReader(open(Path(__file__).with_name("blocks.csv"), newline="")))
for c in auc:
    y = np.array([float(r["mean_reward"]) for r in blocks if r["condition"] == c]).reshape(10, 40)
    assert np.allclose(y.mean(axis=1), auc[c], atol=5e-4), c  # the same runs as auc.csv
    for name, j in (("first block", 0), ("last block", -1)):
        v = y[:, j]
        print(f"{c:12s} {name} {v.mean():+.3f} ± {v.std(ddof=1) / np.sqrt(len(v)):.3f}")
first = np.array([float(r["mean_reward"]) for r in blocks if r["block"] == "1"])
print(f"first block, both conditions: {first.mean():+.3f} (mean of the 20 repetitions)")

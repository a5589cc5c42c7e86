"""Issue 26 §2's screening report (the `dynapse` panel, realizations 0-9 x 2000 games),
written before any of its runs (docs/results/dynapse-confirm/PROTOCOL.md).

    python docs/results/dynapse-confirm/screening.py ROOT   # > docs/results/dynapse/screening.txt

ROOT holds the condition folders of `biodream reproduce dynapse`. Printed: per condition the
AUC over all 40 50-game blocks (the follow-up's endpoint) against the follow-up's own
per-repetition AUCs (docs/results/dynapse-anchor/auc.csv; two-sided Mann-Whitney,
descriptive), the panel's contrasts (AUC from game 50), and the policy lr the confirmation
runs at by the protocol's rule. Conditions not finished (10 x 2000) are named and left out.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats
from biodream.panels import condition_dirs, get_panel
from biodream.stats import StatsError

ANCHOR_CSV = Path(__file__).resolve().parents[1] / "dynapse-anchor" / "auc.csv"
TARGET = "dreaming"
"""The follow-up's condition the lr rule matches (its 40-block AUC)."""


def anchor_aucs(path: Path = ANCHOR_CSV) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(open(path, newline="")))
    return {
        c: np.array([float(r["auc"]) for r in rows if r["condition"] == c])
        for c in ("dreaming", "no dreaming")
    }


def lr_rule(auc40: dict[str, np.ndarray], target: float) -> str:
    """0.004 unless "dreaming, lr 0.002"'s mean 40-block AUC is nearer ``target`` than
    "dreaming"'s (PROTOCOL.md); both must be finished."""
    fast, slow = auc40["dreaming"].mean(), auc40["dreaming, lr 0.002"].mean()
    return "0.002" if abs(slow - target) < abs(fast - target) else "0.004"


def main(root: Path) -> int:
    panel = get_panel("dynapse")
    theirs = anchor_aucs()
    done, auc40 = {}, {}
    for label, d in condition_dirs(panel, root).items():
        try:
            m = stats.load_metrics(d)
        except StatsError:
            print(f"  {label}: no runs")
            continue
        if (m.n_games, m.n_realizations) != (panel.games, panel.realizations):
            print(f"  {label}: not finished ({m.n_realizations} realizations, {m.n_games} games)")
            continue
        done[label], auc40[label] = d, stats.auc(m)
    print("AUC over all 40 blocks (the follow-up's endpoint), against the follow-up's on chip")
    for label, a in auc40.items():
        line = f"  {label:30s} {a.mean():+.3f} ± {a.std(ddof=1) / np.sqrt(a.size):.3f}"
        ref = "dreaming" if label.startswith("dreaming") else "no dreaming"
        if label in ("dreaming", "no dreaming", "dreaming, lr 0.002", "no dreaming, lr 0.002"):
            b = theirs[ref]
            p = mannwhitneyu(a, b, alternative="two-sided").pvalue
            line += f"   follow-up's {ref}: {b.mean():+.3f} ± {b.std(ddof=1) / 10**0.5:.3f}"
            line += f", two-sided Mann-Whitney p = {p:.3g}"
        print(line)
    pairs = [(c, k) for c, k in panel.extra["control"] if c in done and k in done]
    if pairs:
        print("\ncontrasts (AUC from game 50; descriptive)")
        print(stats.format_contrasts(stats.contrasts(done, pairs, 50), 50))
    if {"dreaming", "dreaming, lr 0.002"} <= set(auc40):
        lr = lr_rule(auc40, float(theirs[TARGET].mean()))
        print(f"\nthe confirmation's policy lr (PROTOCOL.md's rule): {lr}")
    else:
        print("\nthe confirmation's policy lr: not decided (both dreaming conditions needed)")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))

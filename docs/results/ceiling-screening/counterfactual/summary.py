"""What each screening run's learned model knows of the counterfactual (issue 25 §3),
from the `biodream diagnose RUN --counterfactual` tables in this folder (descriptive).

    for c in 10-short-dreams-of-5 ceiling-emulator-dynamics-true-reward a-no-model-use \
             b-10-equal-updates; do
      biodream diagnose RUNS/ceiling-screening/$c --counterfactual \
          --out docs/results/ceiling-screening/counterfactual/$c
    done
    python docs/results/ceiling-screening/counterfactual/summary.py > .../summary.txt

Per run and k (policy steps after the action): the model's error on the change of ξ over
the 1 + k steps (RMS over RAM variables, mean over the 3 actions) against the persistence
baseline's (no change) and their ratio, on all rollouts and on those whose ball stays in
play; the rank
correlation of the model's predicted return over the actions with the emulator's (over the
starts where both vary: n); and, on the starts where the emulator's returns differ over the
actions (decisive, their fraction), how often the model's best action is the emulator's
best, against chance (the persistence baseline picks uniformly).
"""

import csv
from pathlib import Path

HERE = Path(__file__).parent


def mean(row: dict, key: str) -> float:
    vals = [float(row[f"{key}_a{a}"]) for a in range(3)]
    return sum(vals) / len(vals)


print(
    f"{'run':40s} {'k':>3s} {'dξ rmse':>8s} {'persist':>8s} {'in play':>8s} {'persist':>8s}"
    f" {'ratio':>6s} {'in-play ratio':>13s} {'spearman (n)':>14s} {'decisive':>9s}"
    f" {'best: model':>12s} {'chance':>7s}"
)
for d in sorted(p for p in HERE.iterdir() if (p / "counterfactual.csv").exists()):
    for r in csv.DictReader(open(d / "counterfactual.csv", newline="")):
        sp = f"{float(r['spearman']):+.2f} ({r['spearman_n']})" if r["spearman_n"] != "0" else "-"
        print(
            f"{d.name:40s} {r['k']:>3s} {mean(r, 'xi_rmse'):8.2f} {mean(r, 'persist_rmse'):8.2f}"
            f" {mean(r, 'xi_rmse_inplay'):8.2f} {mean(r, 'persist_rmse_inplay'):8.2f}"
            f" {mean(r, 'xi_rmse') / mean(r, 'persist_rmse'):6.2f}"
            f" {mean(r, 'xi_rmse_inplay') / mean(r, 'persist_rmse_inplay'):13.2f}"
            f" {sp:>14s} {float(r['decisive']):9.3f} {float(r['best_model_decisive']):12.2f}"
            f" {float(r['best_persist_decisive']):7.2f}"
        )

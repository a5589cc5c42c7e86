"""SPEC §6b reruns against the runs they replace (docs/results.md, "SPEC §6b").

Each pair is cut to the games both have (an unfinished rerun is compared on its first G
games only, and says so). Per condition: the AUC from game 50 (mean of the 50-game block
means, mean ± s.e.m. over realizations), the Hodges-Lehmann shift new - old with its exact
95 % interval and the two-sided Mann-Whitney p; the block means at a few games; and the
awake learner's take-off: how many realizations reach a 50-game block mean >= -1 and >= 0,
and at which game (median over those that do).

    python docs/results/spec-6b/compare.py > docs/results/spec-6b/compare.txt
"""

from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import stats

HERE = Path(__file__).parent
RESULTS = HERE.parent
PAIRS = {
    "Fig 2C no dreaming": ("fig2c-authors-dream/no-dreaming", "fig2c/no-dreaming"),
    "Fig 2C dreaming": ("fig2c-authors-dream/dreaming", "fig2c/dreaming"),
    "Fig 2D": (
        "fig2d-authors-dream/dreaming-no-awake-policy-gradient",
        "fig2d/dreaming-no-awake-policy-gradient",
    ),
}
MARKS = (250, 500, 1000, 1500, 2000)


def cut(m: stats.RunMetrics, games: int) -> stats.RunMetrics:
    cols = {k: v[:, :games] for k, v in m.columns.items()}
    return stats.RunMetrics(m.realization, m.game[:games], cols)


def take_off(m: stats.RunMetrics, level: float) -> str:
    y = stats.block_curve(m)[1]
    hit = [int(np.argmax(row >= level)) for row in y if (row >= level).any()]
    if not hit:
        return f"0/{len(y)}"
    games = [stats.BLOCK * (i + 1) for i in hit]
    return f"{len(hit)}/{len(y)}, median game {int(np.median(games))}"


for name, (old_dir, new_dir) in PAIRS.items():
    if not (HERE / new_dir).exists():
        print(f"{name}: no rerun yet ({new_dir})\n")
        continue
    old, new = stats.load_metrics(RESULTS / old_dir), stats.load_metrics(HERE / new_dir)
    g = min(old.n_games, new.n_games)
    old, new = cut(old, g), cut(new, g)
    done = "full protocol" if g == 2000 else f"UNFINISHED rerun: the first {g} games only"
    print(f"{name}: {new.n_realizations} v {old.n_realizations} realizations, {done}")
    a_old, a_new = stats.auc(old, first_game=50), stats.auc(new, first_game=50)
    for label, a in (("old (before §6b)", a_old), ("new (SPEC §6b)", a_new)):
        mean, sem = stats.mean_sem(a)
        print(f"  {label:17s} AUC from game 50 {mean:+.3f} ± {sem:.3f}")
    hl, lo, hi = stats.hodges_lehmann(a_new, a_old)
    p = mannwhitneyu(a_new, a_old, alternative="two-sided").pvalue
    print(
        f"  shift new - old: HL {hl:+.3f} [{lo:+.3f}, {hi:+.3f}], "
        f"two-sided Mann-Whitney p = {p:.3f}"
    )
    f_old, f_new = stats.final_reward(old), stats.final_reward(new)
    print(
        f"  last 250 of these games: old {f_old.mean():+.3f} ± {stats.mean_sem(f_old)[1]:.3f}, "
        f"new {f_new.mean():+.3f} ± {stats.mean_sem(f_new)[1]:.3f}"
    )
    for label, m in (("old", old), ("new", new)):
        y = stats.block_curve(m)[1].mean(axis=0)
        marks = [f"{k}: {y[k // stats.BLOCK - 1]:+.2f}" for k in MARKS if k <= g]
        print(f"  {label} block means (games)  " + "  ".join(marks))
        print(f"  {label} take-off: block mean >= -1 {take_off(m, -1.0)}; >= 0 {take_off(m, 0.0)}")
    print()

# Fig 2C's own question under SPEC §6b: dreaming against no dreaming, both rerun
new_dirs = {k: HERE / "fig2c" / k for k in ("dreaming", "no-dreaming")}
if all((d / "DONE").exists() or any(d.glob("part*/DONE")) for d in new_dirs.values()):
    m = {k: stats.load_metrics(d) for k, d in new_dirs.items()}
    a = {k: stats.auc(v, first_game=50) for k, v in m.items()}
    hl, lo, hi = stats.hodges_lehmann(a["dreaming"], a["no-dreaming"])
    p = mannwhitneyu(a["dreaming"], a["no-dreaming"], alternative="two-sided").pvalue
    print("Fig 2C under SPEC §6b, dreaming vs no dreaming (AUC from game 50)")
    for k, v in a.items():
        print(f"  {k:12s} {v.mean():+.3f} ± {stats.mean_sem(v)[1]:.3f}  per realization "
              + " ".join(f"{x:+.2f}" for x in np.sort(v)))  # fmt: skip
    print(f"  shift: HL {hl:+.3f} [{lo:+.3f}, {hi:+.3f}], two-sided Mann-Whitney p = {p:.3f}")

print("\nrealizations at the floor: a 50-game block mean of -2 (every point lost) in the first")
print("500 games; their last block mean, and the last game's policy entropy (theirs / the others')")
for name, d in (
    ("Fig 2C dreaming, SPEC §6b", HERE / "fig2c" / "dreaming"),
    ("Fig 2C no dreaming, SPEC §6b", HERE / "fig2c" / "no-dreaming"),
    ("Fig 2D, SPEC §6b", HERE / "fig2d" / "dreaming-no-awake-policy-gradient"),
    ("Fig 2C dreaming, before §6b", RESULTS / "fig2c-authors-dream" / "dreaming"),
    ("Fig 2D, before §6b", RESULTS / "fig2d-authors-dream" / "dreaming-no-awake-policy-gradient"),
):
    v = stats.load_metrics(d)
    y, e = stats.block_curve(v)[1], v.columns["entropy"][:, -1]
    low = [i for i, row in enumerate(y) if (row[:10] == -2).any()]
    rest = [i for i in range(len(y)) if i not in low]
    print(
        f"  {name:30s} {low}: last block {np.round(y[low, -1], 2).tolist()}, entropy "
        f"{np.round(e[low], 2).tolist()} / {e[rest].min():.2f}-{e[rest].max():.2f}"
    )

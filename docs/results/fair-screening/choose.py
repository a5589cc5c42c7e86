"""The fair screening's selection rule, applied (PROTOCOL.md beside this file).

Per cell: the AUC (each realization's mean of the 50-game block means from game 50),
mean ± s.e.m. and sd over the 10 realizations, and the final reward (last 250 games,
mean ± s.e.m.). Per family: the best cell (largest mean AUC to 3 decimals; ties: fewer
replay updates, then the lower lr) and whether it lies on its grid's lr edge, with the
cells the edge rule adds. Once no family asks for an extension: the three cells the
confirmation runs and its n from the power rule. Exits 1 (choosing nothing) while a cell
lacks its 10 x 1000 games, and 2 while the edge rule asks for cells.

    python docs/results/fair-screening/choose.py > docs/results/fair-screening/choose.txt
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu, norm

from biodream import stats
from biodream.panels import FAIR_FAMILIES, FAIR_LRS, condition_dirs, fair_screening

HERE = Path(__file__).resolve().parent
FIRST_GAME = 50
REALIZATIONS, GAMES = 10, 1000
MAX_EXTENSIONS = 3
"""Past the protocol's grid, at most this many factors of 2 per family and direction."""
BASE_LRS = {"no model": (1.0, 16.0), "learned dreams": (0.5, 8.0), "ceiling": (0.5, 8.0)}
"""The protocol's grid edges before any extension (PROTOCOL.md, "Grid")."""
SHIFT, POWER, ALPHA, TESTS, MIN_N = 0.2, 0.8, 0.05, 4, 60
"""The power rule: 80 % power for a 0.2 AUC shift, one-sided, at Holm's strictest level
0.05 / 4 (four primary tests), at least 60 realizations per condition."""


def family(label: str) -> str:
    return label.split(":")[0]


def replays(label: str) -> int:
    return int(label.rsplit(", ", 1)[1].split()[0]) if "replays" in label else 0


def best_of(cells: dict[str, float], grid: dict[str, list]) -> str:
    """The protocol's rule: largest mean AUC to 3 decimals; ties: fewer replays, lower lr."""
    return max(cells, key=lambda k: (round(cells[k], 3), -replays(k), -grid[k][0]))


def edge_asks(fam: str, best: str, grid: dict[str, list]) -> list[str]:
    """The cells the edge rule adds when ``best`` lies on its family's lr edge."""
    lrs = FAIR_LRS[fam]
    f = grid[best][0]
    low, high = BASE_LRS[fam]
    if f == max(lrs) and f < high * 2**MAX_EXTENSIONS:
        new = f * 2
    elif f == min(lrs) and f > low / 2**MAX_EXTENSIONS:
        new = f / 2
    else:
        return []
    if fam == "no model":
        return [f"no model: lr x{new:g}, {n} replays" for n in (0, 1, 3)]
    return [f"{fam}: lr x{new:g}"]


def power_n(sd: float) -> tuple[int, int, float]:
    """Realizations per condition: the normal-approximation n of a one-sided test at
    ALPHA / TESTS for SHIFT / sd, divided by the Mann-Whitney's efficiency 3/pi against
    the t test; rounded up to a multiple of 5 (parts of 5) and at least MIN_N. Returns
    (formula n, chosen n, the simulated power of the Mann-Whitney at the chosen n)."""
    z = norm.ppf(1 - ALPHA / TESTS) + norm.ppf(POWER)
    n_formula = math.ceil(2 * (z * sd / SHIFT) ** 2 / (3 / math.pi))
    n = max(MIN_N, 5 * math.ceil(n_formula / 5))
    rng = np.random.default_rng(0)
    hits = 0
    sims = 2000
    for _ in range(sims):
        a = rng.normal(SHIFT, sd, n)
        b = rng.normal(0.0, sd, n)
        hits += mannwhitneyu(a, b, alternative="greater").pvalue < ALPHA / TESTS
    return n_formula, n, hits / sims


def finished(cell: Path) -> bool:
    """A cell run as one (its ``DONE``) or in parts (every ``part<k>/`` with its ``DONE``;
    their realizations are counted below)."""
    parts = [p for p in stats.run_parts(cell) if p != cell]
    return (cell / "DONE").exists() or (bool(parts) and all((p / "DONE").exists() for p in parts))


def main(root: Path = HERE) -> int:
    panel = fair_screening()
    grid = panel.extra["grid"]
    dirs = condition_dirs(panel, root)
    missing = [k for k, d in dirs.items() if not finished(d)]
    if missing:
        print(f"{len(missing)} of {len(dirs)} cells not finished: {', '.join(missing)}")
        return 1
    runs = {k: stats.load_metrics(d) for k, d in dirs.items()}
    short = [k for k, m in runs.items() if m.n_games < GAMES or len(m.realization) < REALIZATIONS]
    if short:
        print(f"cells without {REALIZATIONS} x {GAMES} games: {', '.join(short)}")
        return 1
    aucs = {k: stats.auc(m, first_game=FIRST_GAME) for k, m in runs.items()}
    print("Fair screening (realizations 0-9 x 1000 games, Pong RAM, --preset authors)")
    print(f"AUC: each realization's mean of the 50-game block means from game {FIRST_GAME}")
    print("± is the s.e.m. over the 10 realizations; sd is their standard deviation\n")
    print(f"{'cell':32s} AUC mean ± s.e.m.   sd      final reward (last 250) mean ± s.e.m.")
    for k, m in runs.items():
        mean, sem = stats.mean_sem(aucs[k])
        fin_mean, fin_sem = stats.mean_sem(stats.final_reward(m))
        sd = float(aucs[k].std(ddof=1))
        print(f"{k:32s} {mean:+.3f} ± {sem:.3f}     {sd:.3f}   {fin_mean:+.3f} ± {fin_sem:.3f}")
    chosen, asks = {}, []
    print()
    for fam in FAIR_FAMILIES:
        cells = {k: float(aucs[k].mean()) for k in runs if family(k) == fam}
        best = best_of(cells, grid)
        more = edge_asks(fam, best, grid)
        lrs = FAIR_LRS[fam]
        where = "on the lr edge" if grid[best][0] in (min(lrs), max(lrs)) else "interior"
        print(f"{fam}: best {best} (mean AUC {cells[best]:+.3f}), {where} of lr x{min(lrs):g}"
              f"-x{max(lrs):g}")  # fmt: skip
        if more:
            print(f"   the edge rule adds: {', '.join(more)}")
        elif where != "interior":
            print(f"   on the edge after {MAX_EXTENSIONS} extensions: not shown tuned")
        chosen[fam] = best
        asks += more
    if asks:
        print("\nno choice yet: the edge rule asks for the cells above")
        return 2
    pooled = math.sqrt(np.mean([aucs[k].var(ddof=1) for k in chosen.values()]))
    n_formula, n, simulated = power_n(pooled)
    print("\nThe confirmation's conditions (the best cell of each family):")
    for fam, k in chosen.items():
        print(f"   {fam}: {k}: {' '.join(panel.conditions[k]) or '(the preset)'}")
    print(f"\nPower: pooled sd of the three chosen cells' AUC {pooled:.3f}; one-sided, level "
          f"{ALPHA}/{TESTS} = {ALPHA / TESTS:.4f}, shift {SHIFT}, power {POWER}:")  # fmt: skip
    print(f"   normal-approximation n / (3/pi) = {n_formula}; chosen n = {n} per condition "
          f"(at least {MIN_N}, a multiple of 5); simulated Mann-Whitney power at n = {n} "
          f"(normal AUCs, 2000 draws): {simulated:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE))

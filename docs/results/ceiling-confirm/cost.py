"""The confirmation's cost, from its committed records (descriptive; not part of the verdict).

    python docs/results/ceiling-confirm/cost.py > cost.txt

Per condition: realizations and games (metrics.csv), the simulator steps of dreams that step
the emulator (the ``dream_sim_steps`` column: not agent interactions, and not free) and the
agent's interactions (``steps``), both summed per realization, and the CPU seconds of one
core (the sum of the CPU column of every part's ``timing.json`` blocks).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from biodream import stats

ROOT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent
CONDITIONS = [
    "b-10-equal-updates",
    "c-best-learner-lr-x4-1-replays",
    "10-short-dreams-of-5",
    "ceiling-emulator-dynamics-true-reward",
]


def per_realization(m: stats.RunMetrics, column: str) -> np.ndarray:
    """(R,) the sum of ``column`` over each realization's games (empty cells, or a column
    no game wrote, count 0)."""
    if column not in m.columns:
        return np.zeros(m.reward.shape[0])
    return np.nansum(m.columns[column], axis=1)


def cpu_seconds(cond: Path) -> float:
    """One core's CPU seconds: every block of every part's timing.json, column 4."""
    runs = stats.run_parts(cond) or [cond]
    return sum(
        float(b[3]) for r in runs for b in json.loads((r / "timing.json").read_text())["blocks"]
    )


def main() -> None:
    print(f"{'condition':40s} {'R':>3s} {'games':>6s} {'sim steps / realization':>24s} "
          f"{'interactions / realization':>27s} {'CPU s (1 core)':>15s}")  # fmt: skip
    for name in CONDITIONS:
        m = stats.load_metrics(ROOT / name)
        sim, steps = per_realization(m, "dream_sim_steps"), per_realization(m, "steps")
        print(f"{name:40s} {m.reward.shape[0]:3d} {m.reward.shape[1]:6d} {sim.mean():24,.0f} "
              f"{steps.mean():27,.0f} {cpu_seconds(ROOT / name):15,.0f}")  # fmt: skip
    print(
        "(sim steps: dream_sim_steps; interactions: steps; CPU: the sum of timing.json's "
        "blocks, one core each, on a shared 2-core machine)"
    )


if __name__ == "__main__":
    main()

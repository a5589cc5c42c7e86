"""The sweep's "lr x1, 0 replays" (world model frozen: model.freeze_after=0) against the
ceiling screening's (a) no model use (the same learner, its model learning): the agent's
columns of metrics.csv must be equal, row for row (docs/results/ceiling-confirm/PROTOCOL.md,
"Changes"). Prints what differs and both runs' CPU seconds; exits 1 if any agent column
differs.

    python docs/results/learner-sweep/same_as_a.py
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SWEEP = HERE / "lr-x1-0-replays" / "metrics.csv"
A = HERE.parent / "ceiling-screening" / "a-no-model-use" / "metrics.csv"
AGENT = ("realization", "seed", "game", "interactions", "reward", "entropy", "agent_rate", "steps")
MODEL = ("model_xi_error", "model_r_error", "model_rate")


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main() -> int:
    sweep, a = rows(SWEEP), rows(A)
    print(
        f"{SWEEP.relative_to(HERE.parent)}: {len(sweep)} rows; {A.relative_to(HERE.parent)}: "
        f"{len(a)} rows"
    )
    bad = len(sweep) != len(a)
    for col in AGENT + MODEL:
        same = sum(x[col] == y[col] for x, y in zip(sweep, a, strict=False))
        print(f"  {col:15s} equal in {same} of {len(a)} rows")
        bad |= col in AGENT and same != len(a)
    print("the agent's columns are equal row for row" if not bad else "the agent's columns DIFFER")
    for name, path in (("sweep, model frozen", SWEEP), ("(a), model learning", A)):
        t = json.loads((path.parent / "timing.json").read_text())
        cpu = sum(block[3] for block in t["blocks"])  # [first game, games, wall s, CPU s]
        print(f"  {name}: {cpu:.0f} s of CPU, {t['seconds']:.0f} s of wall (timing.json)")
    return int(bad)


if __name__ == "__main__":
    sys.exit(main())

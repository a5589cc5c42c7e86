"""The stopped `dynapse` screening's no-dreaming condition (issue 26 §2): its first 1054
games, realizations 0-9 (`metrics.csv`, `config.json` here; commit 1443ade).

    python docs/results/dynapse/screening-stopped/summary.py > .../summary.txt
"""

import csv
from pathlib import Path

import numpy as np

rows = list(csv.DictReader(open(Path(__file__).parent / "no-dreaming" / "metrics.csv")))
R = 10
G = len(rows) // R
r = np.array([float(x["reward"]) for x in rows[: G * R]]).reshape(G, R)
e = np.array([float(x["entropy"]) for x in rows[: G * R]]).reshape(G, R)
print(f"{G} games x {R} realizations")
print(f"mean reward, games 0-49: {r[:50].mean():+.3f}; games 200-{G - 1}: {r[200:].mean():+.3f}")
print(f"games from 200 on with reward -2 (every point lost): {(r[200:] == -2).mean():.2%}")
print(f"policy entropy (nats; uniform: 1.10) in game 0: {e[0].min():.2f}-{e[0].max():.2f}")
print(f"largest policy entropy from game 100 on: {e[100:].max():.3f}")

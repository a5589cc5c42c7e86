"""Calibrate the `dynapse` preset's LIF stand-in (issue 26 §2) on its one public
pre-learning number: the follow-up's first 50-game block, which lies before its learning
starts (game > 50), is -1.658 +- 0.059 (dreaming) and -1.646 +- 0.072 (no dreaming), mean
+- s.e.m. over 10 repetitions each (docs/results/dynapse-anchor/blocks.csv, its block 1).

For each input weight in_w (both modules; 0.001 gives no spike, so a uniform policy) this trains
10 realizations x 50 games of `--preset dynapse --dreams 0` with no policy learning
(agent.start_learn beyond the games), so each game is played by the initial, untrained
policy, and prints per in_w: the mean reward of games 1-50 (the follow-up's first block,
game 0 is in no block) with its s.e.m. over realizations, the policy entropy (nats; uniform
ln 3 = 1.10) and the agent's firing (agent_rate: spikes per neuron per 1-ms step).

    python docs/results/dynapse/calibration/calibrate.py run      # ~1.5 min per in_w, one core
    python docs/results/dynapse/calibration/calibrate.py summary > .../summary.txt
"""

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
IN_W = (0.001, 0.01, 0.02, 0.03, 0.05, 0.1)
GAMES, R = 51, 10
ANCHOR = HERE.parents[1] / "dynapse-anchor" / "blocks.csv"


def follow_up_first_block() -> np.ndarray:
    """The follow-up's block-1 means (games 1-50), its 20 repetitions of both conditions."""
    rows = csv.DictReader(open(ANCHOR, newline=""))
    return np.array([float(r["mean_reward"]) for r in rows if r["block"] == "1"])


def run() -> None:
    for w in IN_W:
        out = HERE / f"in_w-{w}"
        if (out / "metrics.csv").exists():
            continue
        sets = [f"agent.start_learn={GAMES + 1}", f"agent.in_w={w}", f"model.in_w={w}"]
        command = f"train --preset dynapse --dreams 0 --games {GAMES} -B {R} --no-progress"
        command += f" --threads 1 --out {out}"
        subprocess.run(
            [sys.executable, "-m", "biodream", *command.split(), *(f"--set={x}" for x in sets)],
            check=True,
        )
        for junk in ("weights.safetensors", "checkpoint", "reward.png", "records"):
            p = out / junk
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()


def summary() -> None:
    f = follow_up_first_block()
    target = f.mean()
    print(
        f"follow-up, games 1-50 before learning: {target:+.3f} +- "
        f"{f.std(ddof=1) / np.sqrt(len(f)):.3f} (mean +- s.e.m. of its {len(f)} repetitions)"
    )
    print("in_w   reward g1-50 (+- sem)   entropy g1-50 [min, max]   agent_rate")
    distance = {}
    for w in IN_W:
        rows = list(csv.DictReader(open(HERE / f"in_w-{w}" / "metrics.csv")))
        r, e, a = (
            np.array([float(x[k]) for x in rows]).reshape(GAMES, R)[1:]
            for k in ("reward", "entropy", "agent_rate")
        )
        per = r.mean(axis=0)
        distance[w] = abs(per.mean() - target)
        print(
            f"{w:<6} {per.mean():+.3f} +- {per.std(ddof=1) / np.sqrt(R):.3f}        "
            f"{e.mean():.3f} [{e.min():.3f}, {e.max():.3f}]       {a.mean():.4f}"
        )

    near = sorted(distance, key=distance.get)
    print(
        f"the rule, the in_w nearest the follow-up: {near[0]} ({distance[near[0]]:.3f} away; "
        f"next {near[1]}, {distance[near[1]]:.3f})"
    )


if __name__ == "__main__":
    {"run": run, "summary": summary}[sys.argv[1]]()

"""Issue 25's confirmation report (the ceiling of dreaming), written before any of its runs.

    python docs/results/ceiling-confirm/report.py [ROOT]   # > report.txt

ROOT (default docs/results/ceiling-confirm) holds the condition folders of `biodream
reproduce ceiling-confirm` (metrics.csv, config.json). The analysis is the one
pre-registered in docs/results/ceiling-confirm/PROTOCOL.md:

- primary endpoint: each realization's AUC over the 50-game blocks from game 50 to 2000;
  the best ceiling condition against (b) 10 equal updates and against (c) the best tuned
  learner without a model, one-sided Mann-Whitney (ceiling > control), Holm over these two
  pairs (one, where (c) is (b)), Hodges-Lehmann shift with its exact 95 % interval;
- **the ceiling pays** when, against both (b) and (c), its AUC shift (the difference of the
  mean AUCs) is >= 0.2 and its Holm p is < 0.05; the HL shifts are printed beside;
- secondary, descriptive (Holm over their own pairs, not part of the verdict): the ceiling
  against the learned model's branched dreams (what a model that is never wrong adds), and
  the learned model's dreams against (b) and (c); per condition the games until a
  realization's block mean first reaches -0.5, the final reward (last 250 games) and the
  simulator steps per game of the ceiling's dreams (``dream_sim_steps``: not agent
  interactions, and not free).

The machinery is biodream.confirm's (shared with the DYNAP-SE confirmation; moved there
before any confirmation run, the analysis unchanged). The report refuses a verdict until
every condition holds 30 realizations x 2000 games, each with the panel's own config
(realizations 200-229, the condition's options), and while the panel is not registered (the
screening has not chosen yet).
"""

from __future__ import annotations

import sys
from pathlib import Path

from biodream import confirm
from biodream.panels import CEILING_REFERENCE, Panel

FIRST_GAME = 50
PAYS_SHIFT = 0.2
PAYS_P = 0.05
THRESHOLD = -0.5
GAMES_PER_INTERACTION = 1 / 100  # 100 agent steps per Pong game (SPEC: T = 100)


def main(root: Path, panel: Panel | None = None) -> int:
    panel = panel or confirm.registered(
        "ceiling-confirm",
        "PROTOCOL.md: its best ceiling condition and best learner are chosen by the screening",
    )
    if panel is None:
        return 1
    dirs = confirm.ready_runs(panel, root)
    if dirs is None:
        return 1
    pairs = panel.extra["control"]
    ceiling = pairs[0][0]
    print("primary: the ceiling against (b) and (c)")
    confirm.verdict(dirs, pairs, FIRST_GAME, PAYS_SHIFT, PAYS_P)
    controls = [c for _, c in pairs]
    second = [(ceiling, CEILING_REFERENCE)] + [(CEILING_REFERENCE, c) for c in controls]
    confirm.secondary(dirs, second, FIRST_GAME)
    confirm.per_condition(dirs, FIRST_GAME, THRESHOLD, GAMES_PER_INTERACTION)
    return 0


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else here))

"""Issue 26 §2's confirmation report (the DYNAP-SE protocol), written before any of its runs.

    python docs/results/dynapse-confirm/report.py [ROOT]   # > report.txt

ROOT (default docs/results/dynapse-confirm) holds the condition folders of `biodream
reproduce dynapse-confirm` (metrics.csv, config.json). The analysis is the one pre-registered
in docs/results/dynapse-confirm/PROTOCOL.md (the machinery: biodream.confirm):

- primary endpoint: each realization's AUC over the 50-game blocks from game 50 to 2000;
  dreaming against (1) no dreaming with one equal update per game and (2) no dreaming,
  one-sided Mann-Whitney (dreaming > control), Holm over the two, Hodges-Lehmann shift with
  its exact 95 % interval;
- **dreaming pays** when, against both, its mean AUC shift is >= 0.2 and its Holm p < 0.05;
  each control's verdict is printed apart as well;
- secondary, descriptive: the equal update against no dreaming; per condition the games
  until a block mean first reaches 0, the final reward, the 40-block AUC beside the
  follow-up's.

No verdict until the panel is registered (the screening picks its lr) and every condition
holds 30 realizations x 2000 games with the panel's own config.
"""

from __future__ import annotations

import sys
from pathlib import Path

from biodream import confirm, stats
from biodream.panels import Panel

FIRST_GAME = 50
PAYS_SHIFT = 0.2
PAYS_P = 0.05
THRESHOLD = 0.0
GAMES_PER_INTERACTION = 1 / 100  # the dynapse preset's T = 100 agent steps per game
ANCHOR = {"dreaming": -0.145, "no dreaming": -0.736}
"""The follow-up's 40-block AUCs (docs/results/dynapse-anchor/summary.txt)."""


def main(root: Path, panel: Panel | None = None) -> int:
    panel = panel or confirm.registered(
        "dynapse-confirm", "PROTOCOL.md: the screening picks its lr"
    )
    if panel is None:
        return 1
    dirs = confirm.ready_runs(panel, root)
    if dirs is None:
        return 1
    pairs = panel.extra["control"]
    print("primary: dreaming against the equal update and against no dreaming")
    _, rows = confirm.verdict(dirs, pairs, FIRST_GAME, PAYS_SHIFT, PAYS_P)
    for r in rows:
        ok = r.shift_mean >= PAYS_SHIFT and r.p_holm < PAYS_P
        print(f"  against {r.control}: {'pays' if ok else 'does not pay'}")
    confirm.secondary(dirs, [("no dreaming, 1 equal update", "no dreaming")], FIRST_GAME)
    confirm.per_condition(dirs, FIRST_GAME, THRESHOLD, GAMES_PER_INTERACTION)
    print("\nAUC over all 40 blocks (the follow-up's endpoint), beside the follow-up's on chip")
    for label, d in dirs.items():
        a = stats.auc(stats.load_metrics(d))
        theirs = f"  (follow-up {ANCHOR[label]:+.3f})" if label in ANCHOR else ""
        print(f"  {label:30s} {a.mean():+.3f} ± {a.std(ddof=1) / a.size**0.5:.3f}{theirs}")
    return 0


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else here))

"""Issue 15's confirmation report, written before any confirmation result was read.

    python docs/results/dream-confirm/report.py [ROOT]   # > report.txt

ROOT (default docs/results/dream-confirm) holds the condition folders of `biodream reproduce
dream-confirm` (metrics.csv, config.json). The analysis is the one pre-registered in
docs/dreams-that-pay.md:

- primary endpoint: each realization's AUC over the 50-game blocks from game 50 to 2000;
  each variant against (a) no model use and against its own (b) equal-update control,
  one-sided Mann-Whitney (variant > control), Holm over the four (variant, control) pairs,
  Hodges-Lehmann shift with its exact 95 % interval;
- a variant **pays** when, against both (a) and (b), its AUC shift is >= 0.2 and its Holm p
  is < 0.05. "Shift" is read here as the difference of the mean AUCs, as in the screening's
  selection rule; the Hodges-Lehmann shift is printed beside it, and the verdict also says
  whether it is >= 0.2 too;
- secondary endpoints per condition: the games until a realization's block mean first
  reaches -0.5 (median over realizations; "never" counts as the longest), how many reach it,
  and the final reward (mean of the last 250 games, mean ± s.e.m. over realizations).

The report refuses a verdict until all five conditions hold 30 realizations × 2000 games, each
with the panel's own config as it was pre-registered (realizations 100-129, the condition's
options, the `authors` preset of commit afc5ad6 that the runs came from).

Changed on 2026-12-25, after the verdict, only in what the config check compares with: it
compared the runs with today's panel config, and the `authors` preset has since followed SPEC
§6b (four entries the preset of afc5ad6 did not set), so it refused the committed runs as "not
the pre-registered config". It now compares with :func:`pre_registered_config`, today's panel
config with those four entries back at the class defaults that the preset of afc5ad6 left them
at (`SPEC_6B_UNDONE`); every other field must still match. Its output on the committed data is
unchanged (report.txt).
"""

from __future__ import annotations

import sys
from pathlib import Path

from biodream import stats
from biodream.config import Config, load_config
from biodream.figures import FigureError, run_config
from biodream.panels import Panel, condition_config, condition_dirs, get_panel
from biodream.scheduling import config_differences
from biodream.stats import StatsError

FIRST_GAME = 50
PAYS_SHIFT = 0.2
PAYS_P = 0.05
THRESHOLD = -0.5
IGNORED = ("device", "checkpoint_every", "record")
"""Config fields that do not change what a run computes."""
PIECE = ("realization_offset", "realizations")
"""Fields in which the ``part<k>/`` pieces of a condition differ from its config."""
GAMES_PER_INTERACTION = 1 / 100  # 100 agent steps per Pong game (SPEC: T = 100)
SPEC_6B_UNDONE = {
    "agent": {"start_learn": 50, "update_every_episode": False},
    "model": {"zero_diag": True},
    "phases": {"reset_noops": None},
}
"""The `authors` preset's SPEC §6b entries (added after the confirmation ran) set back to the
class defaults, the values of the `authors` preset at afc5ad6, where the preset set only the
four dream options of SPEC §6a (`git show afc5ad6:src/biodream/config.py`)."""


def pre_registered_config(panel: Panel, label: str) -> Config:
    """The config condition ``label`` was pre-registered with: the panel's condition as
    registered, on the `authors` preset of afc5ad6 (today's with :data:`SPEC_6B_UNDONE`)."""
    return condition_config(panel, label, updates=SPEC_6B_UNDONE)


def config_problems(cond_dir: Path, wanted: Config) -> list[str]:
    """How the saved config(s) of a condition differ from the panel's: a condition split into
    ``part<k>/`` runs (same seeds and config as one run) must cover exactly its realizations."""
    parts = [p for p in stats.run_parts(cond_dir) if (p / "config.json").exists()]
    if not parts:
        raise FigureError(f"{cond_dir}: no config.json (nor part*/config.json)")
    if len(parts) == 1:
        return config_differences(run_config(cond_dir), wanted, IGNORED)
    differs, covered = [], []
    for part in parts:
        cfg = load_config(str(part / "config.json"))
        differs += config_differences(cfg, wanted, (*IGNORED, *PIECE))
        covered += range(cfg.realization_offset, cfg.realization_offset + cfg.realizations)
    lo, hi = wanted.realization_offset, wanted.realization_offset + wanted.realizations
    if sorted(covered) != list(range(lo, hi)):
        differs.append(f"realization_offset: parts cover {sorted(covered)}, not {lo}..{hi - 1}")
    return sorted(set(differs))


def main(root: Path) -> int:
    panel = get_panel("dream-confirm")
    dirs = condition_dirs(panel, root)
    unfinished, foreign = [], []
    for label, d in dirs.items():
        try:
            m = stats.load_metrics(d)
            differs = config_problems(d, pre_registered_config(panel, label))
        except (StatsError, FigureError, OSError, ValueError):
            unfinished.append(label)  # not started, or no metrics yet
            continue
        if differs:
            foreign.append(f"{label} ({'; '.join(differs[:3])})")
        elif (m.n_games, m.n_realizations) != (panel.games, panel.realizations):
            unfinished.append(label)
    if foreign:
        print(f"not the pre-registered config: {', '.join(foreign)}: no verdict")
    if unfinished:
        print(f"not finished: {', '.join(unfinished)}: no verdict yet")
    if foreign or unfinished:
        return 1
    pairs = panel.extra["control"]
    rows = stats.contrasts(dirs, pairs, FIRST_GAME)
    print(stats.format_contrasts(rows, FIRST_GAME))
    print()
    for variant in dict.fromkeys(k for k, _ in pairs):
        mine = [r for r in rows if r.condition == variant]
        pays = all(r.shift_mean >= PAYS_SHIFT and r.p_holm < PAYS_P for r in mine)
        hl = all(r.hl_shift >= PAYS_SHIFT for r in mine)
        why = "; ".join(
            f"vs {r.control}: shift {r.shift_mean:+.3f} (HL {r.hl_shift:+.3f}), "
            f"Holm p {r.p_holm:.3g}"
            for r in mine
        )
        print(f"{variant}: {'PAYS' if pays else 'does not pay'} ({why})"
              f"{'; the HL shifts are >= 0.2 too' if pays and hl else ''}")  # fmt: skip
    print(
        f"\nsecondary endpoints (block mean >= {THRESHOLD}; final: last {stats.FINAL_GAMES} games)"
    )
    for label, d in dirs.items():
        s = stats.condition_stats(label, stats.load_metrics(d), THRESHOLD)
        games = s.crossing_median * GAMES_PER_INTERACTION
        when = "never (median)" if games != games else f"{games:.0f} games (median)"
        print(
            f"  {label:24s} reaches {THRESHOLD}: {s.reached:2d}/{s.realizations}, {when:20s}"
            f" final {s.final_mean:+.3f} ± {s.final_sem:.3f}"
        )
    return 0


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else here))

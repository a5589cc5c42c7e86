"""What every pre-registered confirmation report does (docs/results/*-confirm/): refuse a
verdict until each condition holds the panel's own config at full size, then the primary
contrasts (one-sided Mann-Whitney on the per-realization AUC from game 50, Holm over the
primary pairs, Hodges-Lehmann shift with its exact interval) and the rule

    pays  ⇔  for every primary pair: mean AUC shift ≥ ``shift`` and Holm p < ``p``,

then descriptive lines per condition. Each study's ``report.py`` (committed under
``docs/results/<panel>/`` before its first run) names its panel, pairs and thresholds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from biodream.core.config import Config, load_config
from biodream.experiments import curve_stats as stats
from biodream.experiments.curve_stats import Contrast, StatsError
from biodream.experiments.figures import FigureError, held_realizations, run_config
from biodream.experiments.panels import ExperimentError, Panel, condition_config, condition_dirs
from biodream.experiments.registry import get_panel
from biodream.experiments.scheduling import config_differences

IGNORED = ("device", "checkpoint_every", "record")
"""Config fields that do not change what a run computes."""
PIECE = ("realization_offset", "realizations")
"""Fields in which the ``part<k>/`` pieces of a condition differ from its config."""


def config_problems(cond_dir: Path, wanted: Config) -> list[str]:
    """How the saved config(s) of a condition differ from the panel's: parts may hold only
    the panel's realizations, each once (parts not there yet leave the condition unfinished,
    which :func:`ready_runs` says, not foreign)."""
    parts = [p for p in stats.run_parts(cond_dir) if (p / "config.json").exists()]
    if not parts:
        raise FigureError(f"{cond_dir}: no config.json (nor part*/config.json)")
    if len(parts) == 1:
        return config_differences(run_config(cond_dir), wanted, IGNORED)
    differs: list[str] = []
    for part in parts:
        cfg = load_config(str(part / "config.json"))
        differs += config_differences(cfg, wanted, (*IGNORED, *PIECE))
    covered = held_realizations(cond_dir)
    lo, hi = wanted.realization_offset, wanted.realization_offset + wanted.realizations
    if len(set(covered)) < len(covered) or not set(covered) <= set(range(lo, hi)):
        differs.append(f"realization_offset: parts cover {covered}, not {lo}..{hi - 1}")
    return sorted(set(differs))


def registered(name: str, why: str) -> Panel | None:
    """The confirmation panel ``name`` once it is registered in ``panels.PANELS`` (after its
    screening has chosen); else ``None``, with ``why`` printed."""
    try:
        return get_panel(name)
    except ExperimentError:
        print(f"the panel {name} is not registered yet ({why}): no verdict")
        return None


def ready_runs(panel: Panel, root: Path) -> dict[str, Path] | None:
    """The panel's condition folders under ``root`` if every one is finished with the
    panel's own config; else ``None``, with what is missing or foreign printed."""
    dirs = condition_dirs(panel, root)
    unfinished, foreign = [], []
    for label, d in dirs.items():
        try:
            m = stats.load_metrics(d)
            differs = config_problems(d, condition_config(panel, label))
        except (StatsError, FigureError, OSError, ValueError):
            unfinished.append(label)
            continue
        if differs:
            foreign.append(f"{label} ({'; '.join(differs[:3])})")
        elif (m.n_games, m.n_realizations) != (panel.games, panel.realizations):
            unfinished.append(label)
    if foreign:
        print(f"not the pre-registered config: {', '.join(foreign)}: no verdict")
    if unfinished:
        print(f"not finished: {', '.join(unfinished)}: no verdict yet")
    return None if foreign or unfinished else dirs


def verdict(
    dirs: dict[str, Path],
    pairs: Sequence[tuple[str, str]],
    first_game: int,
    shift: float,
    p: float,
) -> tuple[bool, list[Contrast]]:
    """The primary contrasts (Holm over ``pairs``) and whether the condition pays: a mean AUC
    shift ≥ ``shift`` and Holm p < ``p`` against every control. Prints both."""
    rows = stats.contrasts(dirs, list(pairs), first_game)
    print(stats.format_contrasts(rows, first_game))
    print()
    pays = all(r.shift_mean >= shift and r.p_holm < p for r in rows)
    hl = all(r.hl_shift >= shift for r in rows)
    why = "; ".join(
        f"vs {r.control}: shift {r.shift_mean:+.3f} (HL {r.hl_shift:+.3f}), Holm p {r.p_holm:.3g}"
        for r in rows
    )
    extra = f"; the HL shifts are >= {shift} too" if pays and hl else ""
    print(f"{pairs[0][0]}: {'PAYS' if pays else 'does not pay'} ({why}){extra}")
    return pays, rows


def secondary(dirs: dict[str, Path], pairs: Sequence[tuple[str, str]], first_game: int) -> None:
    """Descriptive contrasts, Holm over their own pairs only (not part of the verdict)."""
    print("\nsecondary (descriptive; Holm over these pairs only, not part of the verdict)")
    print(stats.format_contrasts(stats.contrasts(dirs, list(pairs), first_game), first_game))


def per_condition(
    dirs: dict[str, Path], first_game: int, threshold: float, games_per_interaction: float
) -> None:
    """Per condition: AUC, realizations whose block mean reaches ``threshold`` and the median
    games to it, the final reward, and the simulator steps per game where dreams step the
    emulator (``dream_sim_steps``: not agent interactions, and not free)."""
    print(
        f"\nper condition (block mean >= {threshold}; final: last {stats.FINAL_GAMES} games; "
        "simulator steps per game of dreams that step the emulator, not agent interactions)"
    )
    for label, d in dirs.items():
        m = stats.load_metrics(d)
        s = stats.condition_stats(label, m, threshold)
        games = s.crossing_median * games_per_interaction
        when = "never (median)" if games != games else f"{games:.0f} games (median)"
        auc = stats.auc(m, first_game=first_game)
        sim = m.columns.get("dream_sim_steps")
        per_game = 0.0 if sim is None else float(np.nansum(sim) / sim.size)
        sim_text = f"sim steps/game {per_game:.1f}" if not math.isnan(per_game) else ""
        print(
            f"  {label:44s} AUC {auc.mean():+.3f} ± {auc.std(ddof=1) / np.sqrt(auc.size):.3f}"
            f"  reaches {threshold}: {s.reached:2d}/{s.realizations}, {when:20s}"
            f" final {s.final_mean:+.3f} ± {s.final_sem:.3f}  {sim_text}"
        )

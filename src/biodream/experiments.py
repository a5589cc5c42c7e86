"""Running the paper's panels (:mod:`biodream.panels`): train every condition, then draw.

:func:`run_panel` trains every condition into ``out/<condition-slug>/`` (skipping what is
already done, see :mod:`biodream.scheduling`), then draws the figure and writes
``stats.csv``; :func:`redraw` does the last two from saved runs only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from biodream import figures, stats
from biodream.config import Config
from biodream.panels import ExperimentError, Panel, condition_config, condition_dirs, get_panel
from biodream.scheduling import (
    copy_run,
    execute_tasks,
    finished_runs,
    pending_conditions,
    plan_tasks,
    reuse_finished,
    run_key,
    training_cost,
)


def run_panel(panel: Panel, out: Path, **options: Any) -> Path:
    """Train every condition of ``panel`` under ``out``, then draw it and write its stats.

    Each condition runs in ``out/<slug(label)>/``, skipped when already done with the same
    config, and copied from a sibling panel's finished run with the same config (e.g.
    ``runs/fig2c/no-dreaming`` for Fig 3C's "no planning").  With ``jobs`` > 1, conditions
    run in parallel processes (one torch thread each) and, when there are more jobs than
    conditions, a condition's realizations are split into ``part<k>/`` runs
    (``realization_offset`` = k: same numbers as one run).  ``backend="ray"`` runs them as
    Ray tasks instead, on the cluster at ``address`` (see :mod:`biodream.parallel`).
    ``options`` are those of :func:`run_panels`.  Returns ``out``.
    """
    out = Path(out)
    run_panels([(panel, out)], out.parent, **options)
    return out


def run_panels(
    panels: Sequence[tuple[Panel, Path]],
    shared_root: Path | None,
    realizations: int | None = None,
    games: int | None = None,
    preset: str = "authors",
    extra_overrides: Sequence[str] = (),
    jobs: int = 1,
    device: str = "cpu",
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    tensorboard: Path | None = None,
    order: str = "longest",
) -> list[Path]:
    """:func:`run_panel` for several panels (panel, out) in one pool of ``jobs`` workers.

    A condition two panels share (the same config) trains once and is copied; finished
    runs under ``shared_root/<panel>/<condition>/`` are reused the same way (None: never).
    ``order="longest"``: the longest trainings start first; ``"listed"``: in the order of
    ``panels`` and of each panel's conditions.  Every panel is drawn at the end.  Returns
    the output dirs.
    """
    if order not in ("longest", "listed"):
        raise ExperimentError(f"order {order!r} (valid: longest, listed)")
    plans = []
    finished = finished_runs(shared_root) if shared_root is not None else {}
    for panel, out in panels:
        Path(out).mkdir(parents=True, exist_ok=True)
        configs = {
            label: condition_config(
                panel, label, realizations, games, preset, extra_overrides, device
            )
            for label in panel.conditions
        }
        dirs = condition_dirs(panel, out)
        reuse_finished(configs, dirs, finished, progress)
        plans.append((panel, configs, dirs))
    # distinct trainings still to run (a condition two panels share counts once)
    n_pending = len({run_key(c[lb]) for _, c, d in plans for lb in pending_conditions(c, d)})
    n_parts = math.ceil(jobs / n_pending) if n_pending else 1
    tasks: list[tuple[Config, Path]] = []
    copies: list[tuple[Path, Path]] = []
    first: dict[str, Path] = {}
    for panel, configs, dirs in plans:
        todo, skipped = plan_tasks(configs, dirs, jobs, n_parts)
        n_shared = 0
        for cfg, d in todo:
            if run_key(cfg) in first:
                copies.append((first[run_key(cfg)], d))
                n_shared += 1
            else:
                first[run_key(cfg)] = d
                tasks.append((cfg, d))
        if progress:
            shared = f", {n_shared} shared with a panel above" if n_shared else ""
            print(
                f"{panel.name}: {len(todo) - n_shared} training run(s){shared}, "
                f"{skipped} condition(s) already done",
                flush=True,
            )
    if order == "longest":
        tasks.sort(key=lambda t: -training_cost(t[0]))
    execute_tasks(tasks, jobs, progress, backend, address, tensorboard)
    for src, dst in copies:
        copy_run(src, dst)
    for panel, out in panels:
        redraw(panel, out)
    return [Path(out) for _, out in panels]


def reproduce(name: str, out: Path | None = None, **kwargs: Any) -> Path:
    """:func:`run_panel` by panel name; ``out`` defaults to ``runs/<name>``."""
    return run_panel(get_panel(name), Path(out) if out else Path("runs") / name, **kwargs)


def redraw(name: str | Panel, out: Path, quiet: bool = False) -> list[Path]:
    """From saved runs only: draw panel ``name`` (a name or a :class:`Panel`) and, for curve
    panels, write ``stats.csv`` / ``stats.txt`` and, with ``extra["control"]``,
    ``contrasts.txt`` (and print them unless ``quiet``)."""
    panel = get_panel(name) if isinstance(name, str) else name
    out = Path(out)
    paths = figures.draw_panel(panel, out)
    if not panel.inspection:
        dirs = {k: d for k, d in condition_dirs(panel, out).items() if stats.run_parts(d)}
        table = stats.summarize(dirs, threshold=panel.extra.get("threshold", 0.0))
        paths.append(stats.write_stats(table, out / "stats.csv"))
        text = stats.format_table(table)
        (out / "stats.txt").write_text(text + "\n")
        paths.append(out / "stats.txt")
        control = panel.extra.get("control")
        first = panel.extra.get("first_game", stats.BLOCK)
        # contrasts of finished conditions only: a shorter run's AUC misses its best blocks
        games = {r.condition: r.games for r in table.rows}
        done = {k: d for k, d in dirs.items() if games[k] == figures.run_config(d).games}
        # the panel's pairs (extra["control"]: a label, labels, or pairs) among finished runs
        pairs = [
            (k, c)
            for k, c in stats.contrast_pairs(control or [], list(dirs))
            if k in done and c in done
        ]
        if pairs and all(stats.has_blocks_from(games[k], first) for k in done):
            contrast = stats.format_contrasts(stats.contrasts(done, pairs, first), first)
            unfinished = [k for k in dirs if k not in done]
            if unfinished:
                contrast += f"\n(not finished, left out: {', '.join(unfinished)})"
            (out / "contrasts.txt").write_text(contrast + "\n")
            paths.append(out / "contrasts.txt")
            text += "\n\n" + contrast
        if not quiet:
            print(text)
    return paths

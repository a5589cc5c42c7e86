"""Running the paper's panels (:mod:`biodream.experiments.panels`): train every condition,
then draw.

:func:`run_panel` trains every condition into ``out/<condition-slug>/`` (skipping what is
already done, see :mod:`biodream.experiments.scheduling`), then draws the figure and writes
``stats.csv``; :func:`redraw` does the last two from saved runs only.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, ExitStack
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from biodream.core.config import Config
from biodream.experiments import curve_stats as stats
from biodream.experiments import figures
from biodream.experiments.panels import (
    ExperimentError,
    Panel,
    condition_config,
    condition_dirs,
    slug,
)
from biodream.experiments.registry import BUILTIN_PANELS, PANELS, get_panel
from biodream.experiments.scheduling import (
    copy_run,
    execute_tasks,
    finished_runs,
    import_recorded,
    pending_conditions,
    plan_tasks,
    reuse_finished,
    run_key,
    save_records,
    training_cost,
)
from biodream.run.directory import (
    RunError,
    being_written,
    checkpoint_games,
    read_config,
    run_finished,
    run_recorded,
)
from biodream.run.safe_io import (
    ensure_dir,
    is_regular,
    locked_folder,
    open_regular,
    read_text,
    write_text,
)
from biodream.run.training import check_sizes
from biodream.worlds import check_world


def register_panel(panel: Panel) -> Panel:
    """Add a panel of your own (a :class:`Panel`: conditions as label → ``--set``
    overrides, realizations, games, the figure that draws it), so that ``biodream
    reproduce NAME``, ``--status``, ``figure`` and ``list`` know it. Registered from your
    own file, which the command line imports with ``biodream --plugin FILE``. Registering
    a name again replaces it; a built-in panel's name is refused. Returns ``panel``."""
    if not isinstance(panel, Panel):
        raise TypeError(f"register_panel: a biodream.Panel, not {type(panel).__name__}")
    if panel.name in BUILTIN_PANELS:
        raise ValueError(f"register_panel: {panel.name!r} is a built-in panel's name")
    if not panel.conditions:
        raise ValueError(f"register_panel: panel {panel.name!r} has no condition")
    if panel.plot not in figures.PLOTS:
        raise ValueError(
            f"register_panel: panel {panel.name!r}: unknown plot {panel.plot!r} "
            f"(valid: {', '.join(sorted(figures.PLOTS))})"
        )
    PANELS[panel.name] = panel
    return panel


def run_panel(panel: Panel, out: Path, **options: Any) -> Path:
    """Train every condition of ``panel`` under ``out``, then draw it and write its stats.

    Each condition runs in ``out/<slug(label)>/``, skipped when already done with the same
    config, and copied from a sibling panel's finished run with the same config (e.g.
    ``runs/fig2c/no-dreaming`` for Fig 3C's "no planning").  With ``jobs`` > 1, conditions
    run in parallel processes (one torch thread each) and, when there are more jobs than
    conditions, a condition's realizations are split into ``part<k>/`` runs
    (``realization_offset`` = k: the same numbers as one run on CPU, since commit 3865b3a
    made a realization bitwise independent of its batch).  ``backend="ray"`` runs them as
    Ray tasks instead, on the cluster at ``address`` (see :mod:`biodream.experiments.parallel`).
    ``options`` are those of :func:`run_panels`.  Returns ``out``.
    """
    out = Path(out)
    run_panels([(panel, out)], out.parent, **options)
    return out


@dataclass(frozen=True)
class PanelRun:
    """How :func:`run_panels` makes each condition's config and runs the trainings.

    Sizes and config: ``realizations``, ``games``, ``preset`` (None: each panel's own),
    ``extra_overrides`` (``--set``), typed ``updates``, ``device``. The pool: ``jobs``
    workers, ``progress`` bars, ``backend`` (``local`` or ``ray``, at ``address``),
    TensorBoard scalars into ``tensorboard``, ``order`` (``longest`` first, or ``listed``),
    ``parts`` (each condition still to train split into this many ``part<k>/`` runs)."""

    realizations: int | None = None
    games: int | None = None
    preset: str | None = None
    extra_overrides: Sequence[str] = ()
    updates: Mapping[str, Any] | None = None
    device: str = "cpu"
    jobs: int = 1
    progress: bool = True
    backend: str = "local"
    address: str | None = None
    tensorboard: Path | None = None
    order: str = "longest"
    parts: int | None = None


def run_panels(
    panels: Sequence[tuple[Panel, Path]],
    shared_root: Path | None,
    recorded: Path | None = None,
    options: PanelRun | None = None,
    **fields: Any,
) -> list[Path]:
    """:func:`run_panel` for several panels (panel, out) in one pool of ``jobs`` workers.

    A condition two panels share (the same config) trains once and is copied; finished
    runs under ``shared_root/<panel>/<condition>/`` are reused the same way (None: never).
    ``recorded``: a folder of committed records of finished runs (data, no weights; for one
    panel its own folder, e.g. ``docs/results/dynapse-confirm``, for several one folder per
    panel): those with the wanted config count as done (:func:`import_recorded`), and each
    run that finishes here is recorded there as soon as it does (:func:`save_records`).
    ``parts``: split each condition still to train into this many ``part<k>/`` runs (pieces
    of a long condition that each fit a session), instead of as many as keep ``jobs`` busy.
    ``order="longest"``: the longest trainings start first; ``"listed"``: in the order of
    ``panels`` and of each panel's conditions.  Every panel is drawn at the end.  The
    other options are :class:`PanelRun`'s: ``options``, or its fields as keywords
    (``games=2, progress=False``).  Returns the output dirs.
    """
    o = replace(options or PanelRun(), **fields)
    if o.order not in ("longest", "listed"):
        raise ExperimentError(f"order {o.order!r} (valid: longest, listed)")
    all_configs = [  # every config checked before any folder is made
        {
            label: condition_config(
                panel,
                label,
                o.realizations,
                o.games,
                o.preset,
                o.extra_overrides,
                o.device,
                o.updates,
            )
            for label in panel.conditions
        }
        for panel, _ in panels
    ]
    for (panel, _), configs in zip(panels, all_configs, strict=True):
        if any(c.games < 1 for c in configs.values()):
            raise ExperimentError(f"{panel.name}: nothing to train (games is 0)")
        for c in configs.values():
            check_sizes(c)
            check_world(c.world, c.world_options)
    with ExitStack() as locks:
        folders = {os.path.realpath(out): Path(out) for _, out in panels}  # one lock each
        for out in folders.values():  # every panel folder locked before anything is written
            locks.enter_context(lock_panel(out))
        finished = finished_runs(shared_root) if shared_root is not None else {}
        # a panel drawn from another panel's trained run (Fig 4B from Fig 4A's dreaming)
        # trains nothing of its own (see draw_plan)
        drawn = [draw_plan(p, Path(o), shared_root, panels, c) for (p, o), c in zip(
            panels, all_configs, strict=True)]  # fmt: skip
        all_configs = [{} if d else c for d, c in zip(drawn, all_configs, strict=True)]
        keep: dict[Path, tuple[dict[str, Path], dict[str, Path]]] = {}
        if recorded is not None:
            for (panel, out), configs in zip(panels, all_configs, strict=True):
                root = Path(recorded) if len(panels) == 1 else Path(recorded) / panel.name
                records = condition_dirs(panel, root)
                dirs = condition_dirs(panel, Path(out))
                import_recorded(configs, dirs, records, o.progress)
                for label, d in dirs.items():  # each run is recorded there once it finishes
                    keep[d.resolve()] = ({label: d}, {label: records[label]})
        outs = _run_locked(
            panels, all_configs, finished, o,
            [panel for (panel, _), d in zip(panels, drawn, strict=True) if d], shared_root,
            _recorder(keep),
        )  # fmt: skip
        for dirs, records in keep.values():  # and the runs copied from another panel's
            save_records(dirs, records)
        return outs


def _recorder(
    keep: dict[Path, tuple[dict[str, Path], dict[str, Path]]],
) -> Callable[[Path], None] | None:
    """What to call when a run (a condition folder or one of its ``part<k>/``) finishes:
    save its condition's records (:func:`save_records`) where ``keep`` says."""
    if not keep:
        return None

    def record(run: Path) -> None:
        run = Path(run).resolve()
        for d in (run, run.parent):
            if d in keep:
                for saved in save_records(*keep[d]):
                    print(f"recorded: {saved}", flush=True)
                return

    return record


FROM_RUN = "FROM_RUN"
"""In the condition folder of a panel drawn from another panel's trained run: which run."""


def _source_run(panel: Panel, shared_root: Path) -> tuple[Path, Path | None]:
    """The condition folder named by ``panel.extra.from_run`` (panel, condition) under
    ``shared_root``, and the finished run there that holds realization 0 (itself or one of
    its ``part<k>/``; of the panel's world, with dreams), or None."""
    src_panel, label = panel.extra["from_run"]
    base = Path(shared_root) / src_panel / slug(label)
    for d in stats.condition_runs(base):
        try:
            cfg = read_config(d)
        except RunError:
            continue
        if (
            cfg.realization_offset == 0
            and cfg.world == panel.world
            and cfg.phases.n_dreams > 0
            and run_finished(d)
        ):
            return base, d
    return base, None


def draw_plan(
    panel: Panel,
    out: Path,
    shared_root: Path | None,
    panels: Sequence[tuple[Panel, Path]],
    configs: dict[str, Config],
) -> bool:
    """Whether ``panel`` (one with ``extra.from_run``, Fig 4B) is drawn from the trained
    run it names instead of training its own: when that run, beside ``out`` under
    ``shared_root``, is finished, or is trained in this same invocation (``panels``), and
    ``out``'s condition folder holds no training of its own. Says which on stdout."""
    if panel.extra.from_run is None:
        return False
    src_panel, label = panel.extra["from_run"]
    what = f"{src_panel} {label!r}"
    d = next(iter(condition_dirs(panel, out).values()))
    cfg = next(iter(configs.values()))
    own = f"trains its own ({cfg.realizations} x {cfg.games} games)"
    if is_regular(d / FROM_RUN):
        print(f"{panel.name}: drawn from a trained {what} run before ({d / FROM_RUN}); kept")
        return True
    if shared_root is None:
        print(f"{panel.name}: --no-reuse: {own}, not drawn from a trained {what} run")
        return False
    base, src = _source_run(panel, shared_root)
    later = src is None and any(
        p.name == src_panel and label in p.conditions and condition_dirs(p, o)[label] == base
        for p, o in panels
    )
    if src is None and not later:
        print(f"{panel.name}: no finished {what} run in {base}; {own}")
        return False
    if stats.run_parts(d):
        print(f"{panel.name}: {d} holds a training of its own, kept (remove it to draw "
              f"from {base}); {own}")  # fmt: skip
        return False
    when = " once it is trained here" if later else ""
    print(
        f"{panel.name}: drawn from the trained {what} run {src or base}{when} (realization "
        "0: one new game and its dream, nothing learning); not trained"
    )
    return True


def draw_from_run(panel: Panel, out: Path, shared_root: Path) -> Path:
    """The condition folder of a panel drawn from a trained run (:func:`draw_plan`): one
    new game and its dream of the run's realization 0 recorded there
    (:func:`biodream.diagnostics.dream_viewer.record_watch`), with ``FROM_RUN`` naming the
    run. Made in a
    hidden sibling and renamed, so a kill leaves nothing half made; kept when done."""
    from biodream.diagnostics.dream_viewer import record_watch
    from biodream.experiments.scheduling import remove_dead_copies

    d = next(iter(condition_dirs(panel, out).values()))
    if is_regular(d / FROM_RUN):
        return d
    base, src = _source_run(panel, shared_root)
    if src is None:
        raise ExperimentError(f"{panel.name}: {base} holds no finished run to draw from")
    remove_dead_copies(d)
    tmp = d.with_name(f".{d.name}.copy-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        ensure_dir(tmp, out)
        game = record_watch(src, tmp, out)
        write_text(
            tmp / FROM_RUN,
            f"drawn from {src.resolve()}: realization 0's trained networks, one new game "
            f"({game}) and its dream, nothing learning "
            "(biodream.diagnostics.dream_viewer.record_watch)\n",
            out,
        )
        os.rename(tmp, d)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return d


PANEL_LOCK = ".reproduce.lock"
"""The lock file of a panel folder (see :func:`lock_panel`)."""


def lock_panel(out: Path) -> AbstractContextManager[Path]:
    """Hold ``out/.reproduce.lock`` (``out`` created if missing) while ``reproduce`` runs a
    panel there: a second ``reproduce`` of the same folder is refused in one line, instead
    of splitting the panel's conditions between the two. Freed when the process dies."""
    return locked_folder(
        out,
        PANEL_LOCK,
        f"{out}: another `biodream reproduce` is running on this panel folder; "
        "wait for it to end (or see --status)",
    )


def _run_locked(
    panels: Sequence[tuple[Panel, Path]],
    all_configs: list[dict[str, Config]],
    finished: dict[str, Path],
    o: PanelRun,
    drawn: Sequence[Panel] = (),
    shared_root: Path | None = None,
    on_done: Callable[[Path], None] | None = None,
) -> list[Path]:
    plans = []
    for (panel, out), configs in zip(panels, all_configs, strict=True):
        dirs = condition_dirs(panel, out)
        reuse_finished(configs, dirs, finished, o.progress)
        plans.append((panel, configs, dirs))
    # distinct trainings still to run (a condition two panels share counts once)
    n_pending = len({run_key(c[lb]) for _, c, d in plans for lb in pending_conditions(c, d)})
    n_parts = o.parts or (math.ceil(o.jobs / n_pending) if n_pending else 1)
    tasks: list[tuple[Config, Path]] = []
    copies: list[tuple[Path, Path]] = []
    first: dict[str, Path] = {}
    for panel, configs, dirs in plans:
        todo, skipped = plan_tasks(configs, dirs, o.jobs, n_parts)
        n_shared = 0
        for cfg, d in todo:
            if run_key(cfg) in first:
                copies.append((first[run_key(cfg)], d))
                n_shared += 1
            else:
                first[run_key(cfg)] = d
                tasks.append((cfg, d))
        if o.progress and panel not in drawn:  # a drawn panel said what it is drawn from
            shared = f", {n_shared} shared with a panel above" if n_shared else ""
            print(
                f"{panel.name}: {len(todo) - n_shared} training run(s){shared}, "
                f"{skipped} condition(s) already done",
                flush=True,
            )
    if o.order == "longest":
        tasks.sort(key=lambda t: -training_cost(t[0]))
    execute_tasks(tasks, o.jobs, o.progress, o.backend, o.address, o.tensorboard, on_done)
    for src, dst in copies:
        copy_run(src, dst)
    for (panel, out), configs in zip(panels, all_configs, strict=True):
        if panel in drawn and shared_root is not None:
            draw_from_run(panel, Path(out), shared_root)
        redraw(panel, out, configs=configs)
    return [Path(out) for _, out in panels]


RECENT_BLOCKS = 4
"""Time-left estimates use the CPU seconds per game of a run's last blocks in ``timing.json``
(one core's time, whatever else the machine runs; wall seconds for blocks written before
they held CPU time)."""


FINISHED_STATES = ("done", "data only", "recorded", "drawn")
"""``--status`` states of a run with nothing left to train."""


def games_recorded(run_dir: Path) -> int:
    """Games that every realization of ``run_dir`` has in its metrics.csv (0: none or
    unreadable): what a run copied without its checkpoint (committed data) has done."""
    import csv
    import io

    try:  # a regular file of bounded size only: a FIFO there is refused, never waited on
        with open_regular(Path(run_dir) / "metrics.csv") as raw:
            f = io.TextIOWrapper(raw, encoding="utf-8", newline="")
            games: dict[str, set[str]] = {}
            for row in csv.DictReader(f):
                games.setdefault(row["realization"], set()).add(row["game"])
    except (OSError, UnicodeDecodeError, KeyError, csv.Error, RunError):
        return 0
    return min((len(g) for g in games.values()), default=0)


def panel_status(panel: Panel, out: Path, recorded: Path | None = None) -> list[dict[str, Any]]:
    """How far each run of ``panel`` under ``out`` is, without touching it: per condition
    directory (or each of its ``part<k>/`` runs) its state (done, running, stopped, not
    started), games done of its config's, its training (wall) seconds so far and the
    seconds of one core left at the pace of its last blocks (``timing.json``; None when
    unknown). ``recorded`` (``--recorded``: committed records of finished runs, the panel's
    own folder): the runs recorded there that ``out`` lacks are shown too. A finished run's
    committed record (``DONE``, no weights: :func:`run_recorded`, what ``reproduce
    --recorded`` takes as done) is ``recorded``; every game in ``metrics.csv`` without such
    a ``DONE`` is ``data only``. A
    condition split into parts has one more row for the realizations no part holds yet,
    its time left estimated at the CPU pace per realization-game of its started parts."""
    rows: list[dict[str, Any]] = []
    records = condition_dirs(panel, Path(recorded)) if recorded is not None else {}
    for label, cond in condition_dirs(panel, Path(out)).items():
        if is_regular(cond / FROM_RUN):  # drawn from another panel's run: nothing trains
            rows.append({"condition": label, "run": cond, "state": "drawn", "games": 0,
                         "of": 0, "seconds": 0.0, "left": 0.0})  # fmt: skip
            continue
        record = records.get(label)
        runs = _status_runs(cond, record)
        if not runs:
            rows.append(
                {"condition": label, "run": cond, "state": "not started", "games": 0,
                 "of": panel.games, "seconds": 0.0, "left": None}
            )  # fmt: skip
            continue
        own = []
        for d, cfg in runs:
            name = label + (f" ({d.name})" if d not in (cond, record) else "")
            if cfg is None:
                own.append({"condition": name, "run": d, "state": "unreadable", "games": 0,
                            "of": panel.games, "seconds": 0.0, "left": None})  # fmt: skip
            else:
                own.append(_run_status(name, d, cfg))
        rows += own
        if [d for d, _ in runs] not in ([cond], [record]):
            held = {
                r for _, c in runs if c is not None
                for r in range(c.realization_offset, c.realization_offset + c.realizations)
            }  # fmt: skip
            rows += _parts_not_started(panel, label, cond, own, held)
    for r in rows:
        r.pop("pace", None)
        r.pop("realizations", None)
    return rows


def _status_runs(cond: Path, record: Path | None) -> list[tuple[Path, Config | None]]:
    """The runs ``--status`` shows for one condition, in order of their first realization:
    those under ``cond`` with a ``config.json`` and, from ``record`` (its committed
    records), the runs ``cond`` lacks (a ``part<k>`` of another name, or the whole
    condition where ``cond`` has no run); each with its config (None: unreadable)."""
    runs = [d for d in stats.condition_runs(cond) if (d / "config.json").exists()]
    if record is not None and runs != [cond]:
        kept = [d for d in stats.condition_runs(record) if (d / "config.json").exists()]
        if kept == [record]:
            runs = runs or [record]
        else:
            names = {d.name for d in runs}
            runs += [d for d in kept if d.name not in names]

    def config(d: Path) -> Config | None:
        try:
            return read_config(d)
        except RunError:
            return None

    pairs = [(d, config(d)) for d in runs]
    return sorted(pairs, key=lambda dc: -1 if dc[1] is None else dc[1].realization_offset)


def _run_status(name: str, d: Path, cfg: Config) -> dict[str, Any]:
    """One row of :func:`panel_status`: the state, games and time of the run in ``d``."""
    total = cfg.games
    done = max(checkpoint_games(d), 0)
    recorded = games_recorded(d)  # metrics.csv: committed data has no checkpoint
    try:
        timing = json.loads(read_text(d / "timing.json"))  # regular, bounded
        # CPU seconds where the block has them (one core's time, whatever the load)
        blocks = [(int(b[1]), float(b[-1])) for b in timing.get("blocks", [])]
        seconds = float(timing.get("seconds", 0.0))
    except (OSError, ValueError, TypeError, IndexError, AttributeError, RunError):
        blocks, seconds = [], 0.0
    recent = [b for b in blocks if b[0] > 0][-RECENT_BLOCKS:]
    pace = sum(t for _, t in recent) / sum(n for n, _ in recent) if recent else None
    state = (
        "done" if run_finished(d)
        else "recorded" if run_recorded(d)
        else "running" if being_written(d)
        else "data only" if recorded >= total and not done
        else "stopped"
    )  # fmt: skip
    if state in ("data only", "recorded"):
        done = total
    return {
        "condition": name, "run": d, "state": state,
        "games": total if state == "done" else done, "of": total, "seconds": seconds,
        "left": 0.0 if state in FINISHED_STATES else None if pace is None
        else pace * (total - done),
        "pace": pace, "realizations": cfg.realizations,
    }  # fmt: skip


def _parts_not_started(
    panel: Panel, label: str, cond: Path, own: list[dict[str, Any]], held: set[int]
) -> list[dict[str, Any]]:
    """The row of the realizations that no ``part<k>/`` run of the condition holds yet
    (``held``: those its runs hold; none if all are held), its time left at the CPU pace
    per realization-game of its runs (``own``: their rows)."""
    wanted = condition_config(panel, label)
    lo, hi = wanted.realization_offset, wanted.realization_offset + wanted.realizations
    left = [r for r in range(lo, hi) if r not in held]
    if not left:
        return []
    paced = [r for r in own if r.get("pace") and r.get("realizations")]
    per = sum(r["pace"] / r["realizations"] for r in paced) / len(paced) if paced else None
    span = f"{left[0]}-{left[-1]}" if left == list(range(left[0], left[-1] + 1)) else "…"
    return [{
        "condition": f"{label} (realizations {span}: {len(left)} in no part yet)", "run": cond,
        "state": "not started", "games": 0, "of": wanted.games, "seconds": 0.0,
        "left": None if per is None else per * len(left) * wanted.games,
    }]  # fmt: skip


def format_status(panel: Panel, out: Path, rows: list[dict[str, Any]]) -> str:
    """The table ``biodream reproduce --status`` prints (hours of one core per run)."""

    def h(s: float | None) -> str:
        return "?" if s is None else f"{s / 3600:.1f} h"

    w = max(len(r["condition"]) for r in rows)
    head = f"  {'condition':{w}s}  {'state':11s}  {'games':>11s}  {'trained':>8s}  left (1 core)"
    lines = [f"{panel.name} ({out})", head]
    for r in rows:
        games = f"{r['games']}/{r['of']}"
        lines.append(
            f"  {r['condition']:{w}s}  {r['state']:11s}  {games:>11s}  "
            f"{h(r['seconds']):>8s}  {h(r['left'])}"
        )
    if any(r["state"] == "drawn" for r in rows):
        lines.append(f"  drawn: from another panel's trained run (its {FROM_RUN} says which)")
    if any(r["state"] == "data only" for r in rows):
        lines.append(
            "  data only: every game in metrics.csv, no checkpoint, weights or DONE (committed "
            "data that reproduce --recorded does not take as done)"
        )
    if any(r["state"] == "recorded" for r in rows):
        lines.append(
            "  recorded: a finished run's committed record (DONE, no weights; "
            "reproduce --recorded takes it as done)"
        )
    left = [r["left"] for r in rows if r["state"] not in FINISHED_STATES]
    if left:
        unknown = sum(x is None for x in left)
        lines.append(
            f"  left: {h(sum(x for x in left if x is not None))} of one core at the recent pace"
            + (f", and {unknown} run(s) not started or without timing" if unknown else "")
        )
    return "\n".join(lines)


def reproduce(name: str, out: Path | None = None, **kwargs: Any) -> Path:
    """:func:`run_panel` by panel name; ``out`` defaults to ``runs/<name>``."""
    return run_panel(get_panel(name), Path(out) if out else Path("runs") / name, **kwargs)


def _check_panel_dir(panel: Panel, out: Path) -> None:
    """Before anything is drawn: every file ``redraw`` writes can be written (no folder in
    its place), and ``out`` is not the folder of another panel with stats (a curve panel
    would overwrite that panel's stats.csv / stats.txt)."""
    from biodream.experiments.registry import PANELS

    names = [f"{panel.name}.png", f"{panel.name}.pdf", "stats.csv", "stats.txt", "contrasts.txt"]
    for n in names:
        if (out / n).is_dir() and not (out / n).is_symlink():
            raise ExperimentError(f"{out / n}: a folder where {panel.name} writes a file")
    if panel.inspection:  # writes its figure only; inspection panels may share a folder
        return
    others = [
        name
        for name, p in PANELS.items()
        if name != panel.name and not p.inspection and os.path.lexists(out / f"{name}.png")
    ]
    if others and not os.path.lexists(out / f"{panel.name}.png"):
        raise ExperimentError(
            f"{out}: the folder of panel {others[0]}, not of {panel.name}; "
            "give that panel's name or another folder"
        )


def _parts_missing(cond: Path, wanted: Config) -> str | None:
    """Where a condition split into ``part<k>/`` runs does not hold all the realizations
    it was split from (``wanted``: the condition's config), what it holds; else None."""
    runs = [d for d in stats.condition_runs(cond) if (d / "config.json").exists()]
    if not runs or runs == [cond]:
        return None
    held = figures.held_realizations(cond)
    lo, hi = wanted.realization_offset, wanted.realization_offset + wanted.realizations
    if held == list(range(lo, hi)):
        return None
    return f"its parts hold {len(held)} of realizations {lo}..{hi - 1}"


def _below_protocol(
    panel: Panel, table: stats.StatsTable, configs: Mapping[str, Config] | None
) -> str:
    """A note for stats.txt on the conditions with fewer realizations or games than their
    protocol (``configs``' where given, else the panel's own): a smaller or unfinished run."""
    short = []
    for r in table.rows:
        cfg = (configs or {}).get(r.condition) or condition_config(panel, r.condition)
        want = (cfg.realizations, cfg.games)
        if r.realizations < want[0] or r.games < want[1]:
            short.append(f"{r.condition}: {r.realizations} x {r.games} of {want[0]} x {want[1]}")
    if not short:
        return ""
    return "\n(fewer realizations x games than the protocol: " + "; ".join(short) + ")"


def redraw(
    name: str | Panel,
    out: Path,
    quiet: bool = False,
    configs: Mapping[str, Config] | None = None,
) -> list[Path]:
    """From saved runs only: draw panel ``name`` (a name or a :class:`Panel`) and, for curve
    panels, write ``stats.csv`` / ``stats.txt`` and, with ``extra.control``,
    ``contrasts.txt`` (and print them unless ``quiet``). A condition split into parts
    counts as finished only when its parts hold all of its realizations (``configs``: each
    condition's config, default the panel's own); the others are left out of the figure,
    the statistics and the contrasts, with a note (a piece is not read as the whole)."""
    panel = get_panel(name) if isinstance(name, str) else name
    out = Path(out)
    _check_panel_dir(panel, out)
    partial = {}
    for k, d in condition_dirs(panel, out).items():
        missing = _parts_missing(d, (configs or {}).get(k) or condition_config(panel, k))
        if missing is not None:
            partial[k] = missing
            print(f"biodream: note: {k}: {missing}; left out of the figure, stats and "
                  "contrasts", file=sys.stderr, flush=True)  # fmt: skip
    if partial and len(partial) < len(panel.conditions):
        kept = {k: v for k, v in panel.conditions.items() if k not in partial}
        panel = replace(panel, conditions=kept)
    elif partial:
        raise ExperimentError(f"{out}: every condition of {panel.name} is split into parts "
                              "of which some are missing; nothing to draw")  # fmt: skip
    paths = figures.draw_panel(panel, out)
    if not panel.inspection:
        dirs = {k: d for k, d in condition_dirs(panel, out).items() if stats.run_parts(d)}
        table = stats.summarize(dirs, threshold=panel.extra.threshold)
        paths.append(stats.write_stats(table, out / "stats.csv"))
        text = stats.format_table(table)
        if partial:
            text += (
                "\n(left out, not all of its parts are there: "
                + "; ".join(f"{k}: {why}" for k, why in partial.items())
                + ")"
            )
        text += _below_protocol(panel, table, configs)
        write_text(out / "stats.txt", text + "\n")
        paths.append(out / "stats.txt")
        control = panel.extra.control
        first = panel.extra.get("first_game", stats.BLOCK)
        # contrasts of finished conditions only: a shorter run's AUC misses its best blocks
        games = {r.condition: r.games for r in table.rows}
        done = {k: d for k, d in dirs.items() if games[k] == figures.run_config(d).games}
        # the panel's pairs (extra.control: a label, labels, or pairs) among finished runs
        pairs = [
            (k, c)
            for k, c in stats.contrast_pairs(control or [], list(dirs))
            if k in done and c in done
        ]
        if pairs and all(stats.has_blocks_from(games[k], first) for k in done):
            contrast = stats.format_contrasts(stats.contrasts(done, pairs, first), first)
            second = [(k, c) for k, c in panel.extra.secondary if k in done and c in done]
            if second:
                contrast += (
                    "\n\nsecondary, descriptive (Holm over these pairs only; not part of the "
                    "pre-registered test)\n"
                    + stats.format_contrasts(stats.contrasts(done, second, first), first)
                )
            unfinished = [k for k in dirs if k not in done] + list(partial)
            if unfinished:
                contrast += f"\n(not finished, left out: {', '.join(unfinished)})"
            write_text(out / "contrasts.txt", contrast + "\n")
            paths.append(out / "contrasts.txt")
            text += "\n\n" + contrast
        if not quiet:
            print(text)
    return paths

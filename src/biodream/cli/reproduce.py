"""``biodream reproduce``: every condition of one or more paper panels, trained and drawn."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from biodream.cli.common import (
    SHARED_FLAGS,
    add_backend_options,
    add_run_options,
    check_device_option,
    command,
    flag_updates,
    n_jobs,
    name_list,
    nonneg,
    positive,
    print_json,
    set_threads,
    tensorboard_dir,
)


def add_parser(sub) -> None:
    r = command(
        sub,
        "reproduce",
        "run every condition of a paper panel and draw it",
        "Run a panel's protocol (skipping conditions already "
        "complete in --out, resuming unfinished ones, copying conditions another "
        "panel already ran with the same config), then draw its figure and "
        "statistics. Several panels share one pool of --jobs workers, longest "
        "trainings first. `biodream list` shows the panels.",
    )
    _what(r.add_argument_group("what to run"))
    _schedule(r.add_argument_group("how it runs"))
    _look(r.add_argument_group("train nothing, look"))
    add_backend_options(r)
    add_run_options(r, "no progress bars", world=False)


def _what(r) -> None:
    """The panel(s), their sizes and folder, and which conditions."""
    r.add_argument(
        "panel",
        nargs="+",
        help="panel name(s), e.g. fig2c, or `all` (see `biodream list`)",
    )
    r.add_argument(
        "--realizations",
        "-B",
        type=positive,
        default=None,
        help="realizations per condition (default: the panel's, 10)",
    )
    r.add_argument(
        "--games",
        type=nonneg,
        default=None,
        help="games per realization (default: the panel's, 2000)",
    )
    r.add_argument(
        "--out",
        default=None,
        help="directory of the panel's runs (default runs/<panel>); "
        "with several panels, the directory that holds one folder per panel (default runs)",
    )
    r.add_argument(
        "--only",
        type=name_list,
        default=[],
        metavar="COND[,COND]",
        help="run only these conditions (labels or directory names, e.g. planning-n-fut-2); "
        "with --order listed they start in the order given",
    )
    r.add_argument(
        "--skip",
        type=name_list,
        default=[],
        metavar="COND[,COND]",
        help="do not run these conditions",
    )


def _schedule(r) -> None:
    """Reuse, order, parts and committed records of the trainings."""
    r.add_argument(
        "--no-reuse",
        action="store_true",
        help="train every condition here: never copy a finished run with the same config from "
        "another panel's folder beside --out (conditions two panels of this command share "
        "still train once)",
    )
    r.add_argument(
        "--order",
        choices=["longest", "listed"],
        default="longest",
        help="which trainings start first: the longest (the pool ends soonest), or the "
        "panels' and their conditions' order as given (the studies list their controls first, "
        "so pairs finish together when a pool must stop before the end)",
    )
    r.add_argument(
        "--parts",
        type=positive,
        default=None,
        metavar="K",
        help="split each condition still to train into K part<k>/ runs of contiguous "
        "realizations (the same numbers as one run), so that each piece fits a job of limited time "
        "(default: as many as keep --jobs busy)",
    )
    r.add_argument(
        "--recorded",
        default=None,
        metavar="DIR",
        help="committed records of finished runs (DONE, config.json, metrics.csv; no weights), "
        "e.g. docs/results/<panel>: a condition (or part<k>/ run) recorded there with the config "
        "wanted is copied into --out and not trained again, and each run that finishes here is "
        "recorded there at once (with several panels, DIR holds one folder per panel), so a "
        "protocol longer than a session goes on from what was committed",
    )


def _look(r) -> None:
    """Options that train nothing: the status of --out, or its records saved."""
    r.add_argument(
        "--status",
        action="store_true",
        help="train nothing: show how far each condition is in --out (done, running, stopped, "
        "games, hours trained, an estimate of the hours of one core left at its recent CPU pace) "
        "and, with --recorded, which runs are committed there",
    )
    r.add_argument("--json", action="store_true", help="with --status: print it as JSON")
    r.add_argument(
        "--save-records",
        default=None,
        metavar="DIR",
        help="train nothing: copy the record (DONE, config.json, metrics.csv, timing.json; no "
        "weights) of every finished condition or part<k>/ run in --out to DIR (e.g. "
        "docs/results/<panel>), to commit and read back with --recorded",
    )


def _recorded_dir(path: str | None) -> Path | None:
    """``--recorded``: an existing folder, or a clear error."""
    from biodream.experiments.panels import ExperimentError

    if path is None:
        return None
    if not Path(path).is_dir():
        raise ExperimentError(f"--recorded {path}: no such folder")
    return Path(path)


def run(a: argparse.Namespace) -> int:
    from biodream.experiments.panels import ExperimentError, select_conditions
    from biodream.experiments.registry import PANELS, get_panel

    names = (
        [n for n, p in PANELS.items() if p.paper]
        if a.panel == ["all"]
        else list(dict.fromkeys(a.panel))
    )
    panels = select_conditions([get_panel(n) for n in names], a.only, a.skip)
    if not panels:
        raise ExperimentError("--only/--skip left no condition to run")
    check_device_option(a)
    if len(panels) == 1:
        outs = [Path(a.out) if a.out else Path("runs") / panels[0].name]
    else:
        outs = [Path(a.out or "runs") / p.name for p in panels]
    if a.status:
        from biodream.experiments.runner import format_status, panel_status

        rec = _recorded_dir(a.recorded)
        status = {
            p.name: panel_status(
                p, out, None if rec is None else rec if len(panels) == 1 else rec / p.name
            )  # fmt: skip
            for p, out in zip(panels, outs, strict=True)
        }
        if a.json:
            print_json(status)
            return 0
        for p, out in zip(panels, outs, strict=True):
            print(format_status(p, out, status[p.name]))
        return 0
    if a.save_records:
        from biodream.experiments.panels import condition_dirs
        from biodream.experiments.scheduling import save_records

        for p, out in zip(panels, outs, strict=True):
            root = Path(a.save_records) if len(panels) == 1 else Path(a.save_records) / p.name
            saved = save_records(condition_dirs(p, out), condition_dirs(p, root))
            print(f"{p.name}: {len(saved)} record(s) saved in {root}")
            for d in saved:
                print(f"  {d}")
        return 0
    from biodream.experiments.runner import (
        run_panels,  # after the checks above: a refusal needs no torch
    )

    set_threads(a.threads)

    t0 = time.time()
    run_panels(
        list(zip(panels, outs, strict=True)),
        None if a.no_reuse else outs[0].parent,
        realizations=a.realizations,
        games=a.games,
        preset=a.preset,  # None: each panel's own preset, else the default
        extra_overrides=list(a.overrides),
        updates=flag_updates(a, *SHARED_FLAGS),  # typed, never parsed as text
        jobs=n_jobs(a),
        device=a.device or "cpu",
        progress=not a.no_progress,
        backend=a.backend,
        address=a.address,
        tensorboard=tensorboard_dir(a),
        order=a.order,
        recorded=_recorded_dir(a.recorded),
        parts=a.parts,
    )
    for p, out in zip(panels, outs, strict=True):
        print(f"{p.name}: figures and stats in {out}")
    print(f"done in {time.time() - t0:.0f} s")
    return 0

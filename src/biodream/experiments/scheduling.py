"""Which trainings a set of conditions still needs, and how they run.

A condition's run directory is skipped when it holds a finished run of the same config,
resumed when unfinished, refused when its config differs; a condition is split into
``part<k>/`` runs (``realization_offset`` = k) when there are more jobs than conditions;
a finished run of another panel with the same config is copied instead of trained again,
and so is a finished run's committed record (data without weights, ``--recorded``).
Used by :mod:`biodream.experiments.runner` (panels) and :mod:`biodream.experiments.sweep` (grids).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import stat
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from biodream.core.config import Config, load_config
from biodream.experiments import parallel
from biodream.experiments.curve_stats import condition_runs
from biodream.experiments.panels import ExperimentError
from biodream.experiments.registry import PANELS
from biodream.run.directory import (
    LOCK,
    RECORD_FILES,
    SESSION_KEYS,
    lock_run,
    read_config,
    run_finished,
    run_recorded,
)
from biodream.run.safe_io import RunError, ensure_dir, write_text

# --------------------------------------------------------------------------- run directories


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict) and k != "world_options":
            out.update(_flat(v, prefix + k + "."))
        else:
            out[prefix + k] = v
    return out


def config_differences(
    saved: Config, wanted: Config, ignore: Sequence[str] = SESSION_KEYS
) -> list[str]:
    """``key: saved -> wanted`` for every field that differs (except those in ``ignore``)."""
    a, b = _flat(saved.model_dump(mode="json")), _flat(wanted.model_dump(mode="json"))
    return [
        f"{k}: {a.get(k)!r} -> {b.get(k)!r}"
        for k in sorted(set(a) | set(b))
        if k not in ignore and a.get(k) != b.get(k)
    ]


def _check_same(run_dir: Path, wanted: Config, done: bool) -> None:
    """A finished run may have used another device; one to resume must match exactly."""
    saved = load_config(str(run_dir / "config.json"))
    diffs = config_differences(saved, wanted, SESSION_KEYS if done else ())
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; ... ({len(diffs)} in all)" if len(diffs) > 4 else "")
        raise ExperimentError(
            f"{run_dir} holds a run with another config ({shown}); "
            "delete that directory or choose another --out"
        )


def _piece(cfg: Config, offset: int, realizations: int) -> Config:
    return cfg.model_copy(update={"realization_offset": offset, "realizations": realizations})


def _split(cfg: Config, n_parts: int) -> list[Config]:
    """Realizations 0..R-1 in ``n_parts`` contiguous pieces (``realization_offset``)."""
    R, n = cfg.realizations, max(1, min(n_parts, cfg.realizations))
    bounds = [cfg.realization_offset + (R * i) // n for i in range(n + 1)]
    return [_piece(cfg, a, b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def condition_tasks(cfg: Config, cond_dir: Path, n_parts: int = 1) -> list[tuple[Config, Path]]:
    """The (config, directory) trainings still needed for one condition.

    A directory whose ``config.json`` equals the one wanted and that holds ``DONE`` is
    skipped; one without ``DONE`` is trained again (``train`` resumes or restarts it); one
    whose config differs raises :class:`ExperimentError`.  An existing split into
    ``part<k>/`` is kept whatever ``n_parts`` says, so a rerun never mixes layouts.
    """
    cond_dir = Path(cond_dir)
    existing = sorted(cond_dir.glob("part*/config.json"))
    if (cond_dir / "config.json").exists() or not existing:
        pieces = [cfg] if (cond_dir / "config.json").exists() else _split(cfg, n_parts)
    else:
        saved = [load_config(str(p)) for p in existing]
        spans = sorted((c.realization_offset, c.realizations) for c in saved)
        lo, hi = cfg.realization_offset, cfg.realization_offset + cfg.realizations
        covered = [o + k for o, m in spans for k in range(m)]
        if len(set(covered)) != len(covered) or not set(covered) <= set(range(lo, hi)):
            raise ExperimentError(
                f"{cond_dir} holds parts for realizations {sorted(covered)}, not {lo}..{hi - 1}; "
                "delete that directory or choose another --out"
            )
        # parts not started yet (no config.json) fill the gaps between the saved ones, cut
        # where the split of all R realizations into n_parts would cut them (so a resume
        # with the same --parts makes the parts the first run meant, not smaller ones)
        bounds = [lo, *(b for o, m in spans for b in (o, o + m)), hi]
        gaps = [(a, b) for a, b in zip(bounds[::2], bounds[1::2], strict=True) if b > a]
        cuts = [c.realization_offset for c in _split(cfg, n_parts)]
        pieces = [_piece(cfg, o, m) for o, m in spans]
        for a, b in gaps:
            edges = [a, *(x for x in cuts if a < x < b), b]
            pieces += [_piece(cfg, x, y - x) for x, y in zip(edges[:-1], edges[1:], strict=True)]
        pieces.sort(key=lambda c: c.realization_offset)
    if len(pieces) == 1 and not existing:
        planned = [(cfg, cond_dir)]
    else:
        planned = [(c, cond_dir / f"part{c.realization_offset}") for c in pieces]
    todo = []
    for c, d in planned:
        if (d / "config.json").exists():
            done = run_finished(d) or run_recorded(d)
            _check_same(d, c, done)
            if done:
                continue
        todo.append((c, d))
    return todo


# --------------------------------------------------------------------------- training


def _train(cfg: Config, out_dir: Path, progress: bool, log_dir: Path | None = None) -> Path:
    """Train one (part of a) condition in this process; an unfinished directory is resumed."""
    return parallel.train_one(cfg, out_dir, progress, log_dir)


def execute_tasks(
    tasks: list[tuple[Config, Path]],
    jobs: int,
    progress: bool,
    backend: str = "local",
    address: str | None = None,
    tensorboard: Path | None = None,
    on_done: Callable[[Path], None] | None = None,
) -> None:
    """Serial local trainings go through :func:`_train`; the others through
    :func:`biodream.experiments.parallel.run_tasks` (worker processes or Ray tasks).
    ``on_done``: called
    with each task's directory as soon as it has finished."""
    try:
        if backend == "local" and (jobs <= 1 or len(tasks) <= 1):
            logs = parallel.log_dirs(tasks, tensorboard)
            for (cfg, d), log in zip(tasks, logs, strict=True):
                _train(cfg, d, progress, log)
                if on_done is not None:
                    on_done(Path(d))
        else:
            parallel.run_tasks(tasks, jobs, progress, backend, address, tensorboard, on_done)
    except parallel.TaskError as err:
        raise ExperimentError(str(err)) from err


def plan_tasks(
    configs: dict[str, Config], dirs: dict[str, Path], jobs: int = 1, n_parts: int | None = None
) -> tuple[list[tuple[Config, Path]], int]:
    """The trainings still needed for the conditions ``configs`` (label → config) in
    ``dirs`` (label → directory), and how many conditions are already done.

    With more ``jobs`` than conditions still to train, each one's realizations are split
    into ``part<k>/`` runs so that every job has work (see :func:`condition_tasks`);
    ``n_parts`` fixes the split instead.
    """
    pending = pending_conditions(configs, dirs)
    if n_parts is None:
        n_parts = math.ceil(jobs / len(pending)) if pending else 1
    tasks = [t for label in pending for t in condition_tasks(configs[label], dirs[label], n_parts)]
    return tasks, len(configs) - len(pending)


def pending_conditions(configs: dict[str, Config], dirs: dict[str, Path]) -> list[str]:
    """Labels of the conditions that still need training."""
    return [label for label in configs if condition_tasks(configs[label], dirs[label])]


# --------------------------------------------------------------------------- shared runs


def run_key(cfg: Config) -> str:
    """What a run computes, as text: two configs with the same key give the same numbers."""
    flat = _flat(cfg.model_dump(mode="json"))
    return json.dumps({k: v for k, v in flat.items() if k not in SESSION_KEYS}, sort_keys=True)


def finished_runs(root: Path) -> dict[str, Path]:
    """Key → directory of every finished single-directory run in ``root/<panel>/<cond>/``
    (``<panel>`` a name of :data:`PANELS`)."""
    found: dict[str, Path] = {}
    dones = sorted(d for name in PANELS for d in (Path(root) / name).glob("*/DONE"))
    for done in dones:
        if done.parent.name.startswith(".") or not run_finished(done.parent):
            continue  # a copy in progress (see copy_run), or a DONE the run does not back
        try:
            found.setdefault(run_key(load_config(str(done.parent / "config.json"))), done.parent)
        except (OSError, ValueError):
            continue  # not a run this version can read: never reused
    return found


def copy_run(src: Path, dst: Path) -> None:
    """Copy the finished run ``src`` into ``dst`` (absent, or an unfinished run of the same
    config), noting where it came from in ``dst/REUSED``. Atomic: the copy is made in the
    hidden sibling ``.<dst>.copy-<pid>`` and renamed, so a kill leaves ``dst`` as it was
    (a rerun copies again and removes the leftovers of dead processes). ``dst`` is locked
    while it is replaced. Only folders and regular files are copied, none through a link:
    a run holding a link (or a FIFO, a device) is refused with a :class:`RunError` naming
    it, before anything is made (see :func:`unsafe_entry`)."""
    src, dst = Path(src), Path(dst)
    bad = unsafe_entry(src)
    if bad is not None:
        raise RunError(f"{bad}: not a regular file or folder, in a run to copy; not copied")
    remove_dead_copies(dst)
    tmp = dst.with_name(f".{dst.name}.copy-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        _copy_tree(src, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_text(tmp / "REUSED", f"copied from {src.resolve()}\n")
    if not dst.exists():
        os.rename(tmp, dst)
        return
    old = dst.with_name(f".{dst.name}.old-{os.getpid()}")
    try:
        with lock_run(dst):  # no training writes it meanwhile
            os.rename(dst, old)
            os.rename(tmp, dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # left only when dst could not be replaced
    shutil.rmtree(old, ignore_errors=True)


def unsafe_entry(run_dir: Path) -> Path | None:
    """The first path in ``run_dir`` (itself included) that is neither a real folder nor a
    regular file (a link, a FIFO, a device, a socket), or None; the lock file is ignored."""
    run_dir = Path(run_dir)
    if not stat.S_ISDIR(os.lstat(run_dir).st_mode):
        return run_dir
    for entry in sorted(os.scandir(run_dir), key=lambda e: e.name):
        if entry.name == LOCK:
            continue
        if entry.is_dir(follow_symlinks=False):
            bad = unsafe_entry(Path(entry.path))
            if bad is not None:
                return bad
        elif not entry.is_file(follow_symlinks=False):
            return Path(entry.path)
    return None


_NOFOLLOW_READ = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
_NEW_FILE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)


def _copy_tree(src: Path, dst: Path) -> None:
    """Copy the folders and regular files of ``src`` into the new folder ``dst``, each file
    opened without following a link and checked regular (a link planted after
    :func:`unsafe_entry` looked is refused, never followed); the lock file is left out."""
    os.mkdir(dst)
    for entry in sorted(os.scandir(src), key=lambda e: e.name):
        if entry.name == LOCK:
            continue
        s, d = Path(entry.path), dst / entry.name
        if entry.is_dir(follow_symlinks=False):
            _copy_tree(s, d)
            continue
        try:
            fd = os.open(s, _NOFOLLOW_READ)
        except OSError:
            raise RunError(f"{s}: not a regular file, in a run to copy; not copied") from None
        with os.fdopen(fd, "rb") as fin:
            if not stat.S_ISREG(os.fstat(fin.fileno()).st_mode):
                raise RunError(f"{s}: not a regular file, in a run to copy; not copied")
            os.set_blocking(fin.fileno(), True)
            with os.fdopen(os.open(d, _NEW_FILE, 0o644), "wb") as fout:
                shutil.copyfileobj(fin, fout, 2**20)
        shutil.copystat(s, d, follow_symlinks=False)


def remove_dead_copies(dst: Path) -> None:
    """Leftovers of :func:`copy_run` in processes that died (killed mid-copy)."""
    for p in dst.parent.glob(f".{dst.name}.*-*"):
        kind, _, pid = p.name[len(dst.name) + 2 :].partition("-")
        if kind in ("copy", "old") and pid.isdigit() and not parallel.process_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def reuse_finished(
    configs: dict[str, Config], dirs: dict[str, Path], finished: dict[str, Path], progress: bool
) -> None:
    """Fill each condition directory that holds no finished run with a copy of an identical
    finished run of another panel (Fig 3C's "no planning" is Fig 2C's "no dreaming")."""
    for label, cfg in configs.items():
        d, src = dirs[label], finished.get(run_key(cfg))
        if src is None or src.resolve() == d.resolve() or run_finished(d) or run_recorded(d):
            continue
        if any(d.glob("part*/config.json")):
            continue  # a split run in progress: keep its layout
        if (d / "config.json").exists():
            _check_same(d, cfg, done=False)
        bad = unsafe_entry(src)
        if bad is not None:  # trained here instead: a run with links is never copied
            print(
                f"biodream: note: {label}: {src} has the same config but holds {bad}, not a "
                "regular file or folder; not copied, trained here",
                file=sys.stderr,
                flush=True,
            )
            continue
        copy_run(src, d)
        if progress:
            print(f"{label}: same config as {src}, copied (not trained again)", flush=True)


def import_recorded(
    configs: dict[str, Config], dirs: dict[str, Path], records: dict[str, Path], progress: bool
) -> int:
    """Copy into each condition directory (``dirs``) the records of its finished runs kept
    in ``records`` (label -> folder; committed data, :func:`biodream.run.directory.run_recorded`):
    the whole condition, or each of its ``part<k>/`` runs, when its config is the one wanted
    for its realizations. Such a run counts as done and is not trained again, so a protocol
    longer than a session goes on from what an earlier session committed. A record that is
    not believed, of another config, or in another layout than the runs already here is
    left out with a note on stderr (trained here). Returns the number of runs copied."""
    copied = 0
    for label, cfg in configs.items():
        base, d = Path(records[label]), Path(dirs[label])
        whole = (base / "config.json").exists()
        for src in condition_runs(base):
            note = _record_problem(src, cfg, whole, d)
            dst = d if whole else d / src.name
            if note is None and (dst / "config.json").exists():
                if run_finished(dst) or run_recorded(dst):
                    continue  # done here already
                _check_same(dst, read_config(src), done=False)  # an unfinished run of it
            if note is not None:
                print(f"biodream: note: {label}: {src}: {note}; trained here",
                      file=sys.stderr, flush=True)  # fmt: skip
                continue
            ensure_dir(d)
            copy_run(src, dst)
            copied += 1
            if progress:
                print(f"{label}: the record in {src} is done (not trained again)", flush=True)
    return copied


def save_records(dirs: dict[str, Path], records: dict[str, Path]) -> list[Path]:
    """Copy the record (:data:`biodream.run.directory.RECORD_FILES`: data, never weights) of every
    finished run of each condition directory (``dirs``; itself or its ``part<k>/`` runs) to
    the same place under ``records`` (label -> folder), to commit: what
    :func:`import_recorded` reads back. An identical record there is kept; another one is
    never overwritten (a note on stderr). Returns the folders written."""
    written = []
    for label, d in dirs.items():
        d = Path(d)
        for run in condition_runs(d):
            if not run_finished(run):
                continue
            dst = Path(records[label]) if run == d else Path(records[label]) / run.name
            if (dst / "DONE").exists():
                if (dst / "DONE").read_bytes() != (run / "DONE").read_bytes():
                    print(f"biodream: note: {label}: {dst} holds another record; kept, "
                          f"{run}'s not saved", file=sys.stderr, flush=True)  # fmt: skip
                continue
            ensure_dir(dst)
            for name in RECORD_FILES:  # DONE last: a record without it is not one
                if name != "DONE" and (run / name).exists():
                    shutil.copyfile(run / name, dst / name)
            shutil.copyfile(run / "DONE", dst / "DONE")
            written.append(dst)
    return written


def _record_problem(src: Path, cfg: Config, whole: bool, d: Path) -> str | None:
    """Why the record ``src`` cannot stand for (a part of) the condition ``cfg`` in ``d``."""
    if not run_recorded(src):
        return "not a finished run's record (DONE's checksums do not hold, or rows are missing)"
    saved = read_config(src)
    lo, hi = cfg.realization_offset, cfg.realization_offset + cfg.realizations
    a, b = saved.realization_offset, saved.realization_offset + saved.realizations
    wanted = cfg if whole else _piece(cfg, a, saved.realizations)
    if not whole and not lo <= a < b <= hi:
        return f"realizations {a}..{b - 1}, outside this condition's {lo}..{hi - 1}"
    diffs = config_differences(saved, wanted)
    if diffs:
        return "another config (" + "; ".join(diffs[:3]) + ")"
    if whole and any(d.glob("part*/config.json")):
        return f"one run, while {d} holds part<k>/ runs"
    if not whole and (d / "config.json").exists():
        return f"a part<k>/ run, while {d} holds one run"
    return None


def training_cost(cfg: Config) -> float:
    """Rough relative cost of a training, to start the longest first."""
    ph = cfg.phases
    return cfg.games * cfg.realizations * (1 + 0.2 * ph.n_dreams + (0.2 if ph.n_fut else 0))

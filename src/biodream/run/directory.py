"""The run directory on disk: what a run writes and how it is read back.

```
RUN_DIR/
  config.json          the resolved Config (everything needed to repeat the run)
  metrics.csv          one row per (realization, game), appended and flushed per game
  weights.safetensors  final weights of both modules, (B, ...) each
  checkpoint/          last good checkpoint (state.safetensors + state.json)
  records/             game_<G>.npz, dream_<G>.npz (``--record``)
  DONE                 present once every game is done (believed only if the checkpoint
                       and metrics.csv agree)
  .lock                held (fcntl.flock) by the one process writing the run
```
"""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load, save

from biodream.core.config import Config, ConfigError, build_config
from biodream.run.safe_io import (
    TENSOR_LIMIT,
    RunError,
    append_bytes,
    ensure_dir,
    is_regular,
    open_regular,
    read_bytes,
    read_text,
    write_bytes,
)

METRICS = (
    "realization",
    "seed",
    "game",
    "interactions",
    "reward",
    "model_xi_error",
    "model_r_error",
    "entropy",
    "agent_rate",
    "model_rate",
    "dream_return",
    "steps",
    "dream_env_steps",
)


INTEGER_METRICS = frozenset(
    ("realization", "seed", "game", "interactions", "steps", "dream_env_steps", "dream_sim_steps")
)
"""The columns written as integers (the others as floats)."""

SIM_METRICS = ("dream_sim_steps",)
"""The columns after :data:`METRICS` of a run whose branched dreams step the emulator
(``phases.branch_dynamics=emulator`` or ``branch_reward=emulator``,
:mod:`biodream.variants.ceiling`):
its emulator steps per game, neither interactions nor ``dream_env_steps``. Other runs'
metrics.csv is unchanged."""


def metrics_columns(cfg: Config) -> tuple[str, ...]:
    """The header of a run's metrics.csv."""
    ph = cfg.phases
    sim = ph.branch_dynamics == "emulator" or ph.branch_reward == "emulator"
    return METRICS + SIM_METRICS if sim else METRICS


LOCK = ".lock"
CONFIG_LIMIT = 2**20
"""Largest config.json read (a resolved config is a few KiB)."""
SESSION_KEYS = ("device", "checkpoint_every")
"""Config fields that do not change what a run computes: ``--resume`` may change them for its
session (config.json keeps the saved ones), and a finished run's skip check ignores them."""


def config_hash(run_dir: Path) -> str:
    """SHA-256 of the run's ``config.json`` as saved (parsed, sorted keys, without
    :data:`SESSION_KEYS`). Taken from the file, not from the :class:`Config` this version
    reads from it, so a later version that adds options (with defaults) still resumes the
    run, while an edited config.json is still refused."""
    try:
        saved = json.loads(read_text(Path(run_dir) / "config.json", CONFIG_LIMIT))
        if not isinstance(saved, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as err:
        raise RunError(f"{run_dir}/config.json: cannot read it ({err})") from None
    data = {k: v for k, v in saved.items() if k not in SESSION_KEYS}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


@contextmanager
def lock_run(path: Path) -> Iterator[None]:
    """Hold ``path/.lock`` exclusively while writing the run directory ``path`` (created if
    missing). A second writer gets :class:`RunError`; the kernel frees the lock when the
    holder dies, so a killed run never blocks its resume."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RunError(f"{path} is a file, not a run directory; choose another --out")
    path.mkdir(parents=True, exist_ok=True)
    fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunError(
                f"{path} is being written by another biodream process; wait for it to end"
            ) from None
        yield
    finally:
        os.close(fd)


def checkpoint_games(path: Path) -> int:
    """``games_done`` in the metadata of ``path/checkpoint/state.safetensors`` (0: none);
    a quick look, not a check (:func:`biodream.run.training.load_checkpoint` checks)."""
    state = Path(path) / "checkpoint" / "state.safetensors"
    if not state.exists():
        return 0
    if not is_regular(state):
        return -1
    try:
        with safe_open(str(state), "pt") as f:
            return int((f.metadata() or {})["games_done"])
    except (SafetensorError, OSError, KeyError, ValueError):
        return -1


DONE_FILES = ("weights.safetensors", "checkpoint/state.safetensors", "metrics.csv")
"""The files whose SHA-256 ``DONE`` holds (JSON): a finished run is believed only while
they are the files it finished with."""


def file_sha256(path: Path) -> str:
    """SHA-256 of a regular file's bytes (:func:`biodream.run.safe_io.open_regular`)."""
    h = hashlib.sha256()
    with open_regular(path, None) as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def done_record(path: Path) -> str:
    """The text of ``DONE`` for the run in ``path`` as it is now."""
    saved = {n: file_sha256(Path(path) / n) for n in DONE_FILES}
    saved["config_sha256"] = config_hash(Path(path))
    return json.dumps(saved, sort_keys=True)


def run_finished(path: Path) -> bool:
    """A ``DONE`` the run backs: its checkpoint covers every game, ``metrics.csv`` holds a
    row per (realization, game) and the final weights are there, and (a ``DONE`` that
    holds checksums, as :func:`done_record` writes) each of :data:`DONE_FILES` is the
    file the run finished with (a truncated, flipped or edited one is not believed)."""
    path = Path(path)
    if not is_regular(path / "DONE") or not is_regular(path / "weights.safetensors"):
        return False
    try:
        cfg = read_config(path)
        with open_regular(path / "metrics.csv", None) as f:
            rows = sum(1 for line in f if line.strip()) - 1
        done = read_text(path / "DONE", CONFIG_LIMIT).strip()
        if done:
            saved = json.loads(done)
            if not isinstance(saved, dict) or any(
                saved.get(n) != file_sha256(path / n) for n in DONE_FILES
            ):
                return False
            if saved.get("config_sha256") != config_hash(path):
                return False
    except (RunError, OSError, ValueError):
        return False
    return checkpoint_games(path) == cfg.games and rows == cfg.games * cfg.realizations


RECORD_FILES = ("DONE", "config.json", "metrics.csv", "timing.json")
"""What a finished run's record holds (what docs/results commits of it: data, never weights)."""


def run_recorded(path: Path) -> bool:
    """A finished run's record without its weights (:data:`RECORD_FILES`, committed data):
    ``DONE`` holds the checksums of :func:`done_record`, and ``metrics.csv`` and
    ``config.json`` are still the files the run finished with, ``metrics.csv`` with a row
    per (realization, game). An empty ``DONE`` (an older run's, no checksums) is not believed."""
    path = Path(path)
    try:
        saved = json.loads(read_text(path / "DONE", CONFIG_LIMIT).strip() or "null")
        if not isinstance(saved, dict) or saved.get("config_sha256") != config_hash(path):
            return False
        if saved.get("metrics.csv") != file_sha256(path / "metrics.csv"):
            return False
        cfg = read_config(path)
        with open_regular(path / "metrics.csv", None) as f:
            rows = sum(1 for line in f if line.strip()) - 1
    except (RunError, OSError, ValueError):
        return False
    return rows == cfg.games * cfg.realizations


def atomic_write_text(path: Path, text: str, root: Path | None = None) -> None:
    """Write to a temporary file, fsync, rename: a kill leaves either old or new file;
    no link is followed (:func:`biodream.run.safe_io.write_bytes`, folders checked from
    ``root``, default ``path``'s folder)."""
    write_bytes(path, text.encode(), root)


def atomic_save_tensors(
    path: Path, tensors: dict[str, torch.Tensor], meta=None, root: Path | None = None
) -> None:
    """As :func:`atomic_write_text`; a failed write (disk full) raises OSError."""
    try:
        data = save({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, metadata=meta)
    except SafetensorError as err:
        code = re.search(r"os error (\d+)", str(err))
        n = int(code.group(1)) if code else errno.EIO
        raise OSError(n, os.strerror(n), str(path)) from None
    write_bytes(path, data, root)


def load_tensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """The tensors and metadata of a safetensors file that is a regular file (never a
    FIFO) of at most :data:`biodream.run.safe_io.TENSOR_LIMIT` bytes; a file that does not
    parse is a :class:`RunError` naming it."""
    path = Path(path)
    try:
        data = read_bytes(path, TENSOR_LIMIT)
        t = load(data)
        n = int.from_bytes(data[:8], "little")
        head = json.loads(data[8 : 8 + n])
        meta = head.get("__metadata__") or {}
        if not isinstance(meta, dict) or not all(isinstance(v, str) for v in meta.values()):
            raise ValueError("bad metadata")
    except (SafetensorError, ValueError, TypeError, AttributeError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise RunError(f"{path}: not a readable safetensors file ({msg})") from None
    except OSError as err:
        raise RunError(f"{path}: cannot read it ({err.strerror or err})") from None
    return t, meta


def read_config(run_dir: Path) -> Config:
    """The run's config.json, a regular file of at most :data:`CONFIG_LIMIT` bytes (a FIFO
    is refused, never waited on), checked by :func:`biodream.core.config.build_config`."""
    path = Path(run_dir) / "config.json"
    if not os.path.lexists(path):
        raise RunError(f"{run_dir}: not a run directory (no config.json)")
    try:
        data = json.loads(read_text(path, CONFIG_LIMIT))
        if not isinstance(data, dict):
            raise RunError(f"{path}: broken config (not a JSON object)")
        return build_config(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise RunError(f"{path}: broken config ({err})") from None
    except OSError as err:
        raise RunError(f"{path}: cannot read config ({err.strerror or err})") from None
    except ConfigError as err:
        raise RunError(f"{path}: {err}") from None


class RunDir:
    """A run directory being written."""

    def __init__(self, path: Path, cfg: Config):
        self.path, self.cfg = Path(path), cfg
        self.records = self.path / "records"
        self.checkpoint = self.path / "checkpoint"
        self.checkpoint_meta: dict[str, str] = {}
        """The metadata of the checkpoint :func:`biodream.run.training.load_checkpoint` loaded."""

    @classmethod
    def create(cls, path: Path, cfg: Config, resume: bool = False, write: bool = True) -> RunDir:
        """Open ``path`` for ``cfg``: new, or (``resume``) the same run to continue.

        A directory that holds a different run is never touched. With ``write=False``
        nothing is written yet: call :meth:`write_config` once the run is known to start
        (so a bad world option leaves no half-made run directory behind).
        """
        path = Path(path)
        cfg_path = path / "config.json"
        if path.exists() and not path.is_dir():
            raise RunError(f"{path} is a file, not a run directory; choose another --out")
        if os.path.lexists(cfg_path):
            old = read_config(path)
            if _without_session(old, resume) != _without_session(cfg, resume):
                raise RunError(
                    f"{path} holds a different run (its config.json differs); "
                    "choose another --out or resume it with --resume"
                )
            if not resume:
                raise RunError(f"{path} already holds this run; continue it with --resume")
        elif path.exists() and any(
            not p.name.endswith(".tmp") and p.name != LOCK for p in path.iterdir()
        ):
            raise RunError(f"{path} is not empty and holds no run; choose another --out")
        run = cls(path, cfg)
        if write:
            run.write_config()
        return run

    def write_config(self) -> None:
        """Create the directory and its ``config.json`` (kept if already there)."""
        ensure_dir(self.path)
        cfg_path = self.path / "config.json"
        if not os.path.lexists(cfg_path):
            atomic_write_text(cfg_path, self.cfg.to_json() + "\n", self.path)

    @property
    def done(self) -> bool:
        return run_finished(self.path)

    # -- metrics ---------------------------------------------------------------------
    def truncate_metrics(self, games_done: int, sha256: str | None = None) -> None:
        """Keep exactly the rows of games < games_done (those the checkpoint covers).

        Rows a killed run wrote after its last checkpoint (a half-written last line
        included) are dropped: the resumed run writes them again. Rows the checkpoint
        covers are fsynced before it is written, so a missing one means a damaged file;
        ``sha256`` (the checkpoint's ``metrics_sha256``) is the checksum of the header and
        those rows: an edited one is refused.
        """
        path = self.path / "metrics.csv"
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise RunError(f"{path}: not a regular file (a link or a folder); damaged run")
        if not path.exists():
            if games_done > 0:
                raise RunError(
                    f"{path}: missing, but the checkpoint covers {games_done} games; damaged run"
                )
            return
        if games_done == 0:
            path.unlink()
            return
        try:
            lines = read_text(path, None).splitlines(keepends=True)
            rows = list(csv.reader(lines))
        except csv.Error as err:
            raise RunError(f"{path}: not a text CSV ({err}); damaged run") from None
        columns = metrics_columns(self.cfg)
        if not rows or rows[0] != list(columns):
            raise RunError(f"{path}: not the metrics.csv of this run (bad header)")
        gi = columns.index("game")
        keep = [
            i
            for i, r in enumerate(rows[1:], 1)
            if len(r) == len(columns) and r[gi].isdigit() and int(r[gi]) < games_done
        ]
        if len(keep) != games_done * self.cfg.realizations:
            raise RunError(
                f"{path}: {len(keep)} rows for the {games_done} games the checkpoint "
                f"covers, expected {games_done * self.cfg.realizations}; damaged run"
            )
        text = "".join([lines[0], *(lines[i] for i in keep)])
        if sha256 is not None and hashlib.sha256(text.encode()).hexdigest() != sha256:
            raise RunError(
                f"{path}: the rows of the {games_done} games the checkpoint covers were "
                "edited (checksum mismatch); damaged run"
            )
        if len(keep) == len(rows) - 1:
            return
        atomic_write_text(path, text, self.path)

    def append_metrics(self, rows: list[dict]) -> None:
        path = self.path / "metrics.csv"
        columns = metrics_columns(self.cfg)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
        if not os.path.lexists(path):
            w.writeheader()
        for row in rows:
            w.writerow({k: _fmt(row.get(k)) for k in columns})
        append_bytes(path, buf.getvalue().encode(), self.path)

    def metrics_sha256(self) -> str:
        """SHA-256 of metrics.csv as it is now (the checkpoint keeps it: the rows it covers)."""
        return file_sha256(self.path / "metrics.csv")

    def mark_done(self) -> None:
        atomic_write_text(self.path / "DONE", done_record(self.path) + "\n", self.path)


def _without_session(cfg: Config, resume: bool) -> dict:
    data = cfg.model_dump()
    return {k: v for k, v in data.items() if k not in SESSION_KEYS} if resume else data


def _fmt(x) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        if math.isnan(x):
            return ""
        return repr(x)
    return str(x)


def being_written(path: Path) -> bool:
    """Whether a process holds ``path/.lock`` now (a run in progress); a look, never a hold
    that could block a writer: a shared lock is tried and given back at once."""
    lock = Path(path) / LOCK
    if not lock.is_file():
        return False
    fd = os.open(lock, os.O_RDONLY | os.O_NOFOLLOW)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing gives a held lock back
    return False

"""The run's saved state: the checkpoint format (``checkpoint/state.safetensors``), the
training clock (``timing.json``) and the weights file (``weights.safetensors``).

A checkpoint holds the learned tensors of both modules
(:data:`biodream.core.networks.STATE_TENSORS`)
and their optimizers' state, the range of ξ seen awake, the interactions, the variants' state
(hook ``tensors``), and each world's state; its metadata a checksum over all of it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from biodream.core.networks import STATE_TENSORS
from biodream.core.phases import System
from biodream.core.variant import Variants
from biodream.run.directory import (
    RunDir,
    RunError,
    atomic_save_tensors,
    atomic_write_text,
    config_hash,
    load_tensors,
)
from biodream.run.provenance import provenance
from biodream.run.safe_io import TEXT_LIMIT, ensure_dir, read_text
from biodream.worlds.base import UntrustedState


def digest(t: dict[str, torch.Tensor], meta: dict[str, str]) -> str:
    """SHA-256 of names, dtypes, shapes and bytes, and of every metadata entry: a damaged
    or edited checkpoint is refused, not used. Not a signature: see ``--trust-pickle``."""
    h = hashlib.sha256()
    for k in sorted(meta):
        if k != "sha256":
            h.update(f"meta|{k}|{meta[k]}|".encode())
    for k in sorted(t):
        v = t[k].detach().contiguous().cpu()
        h.update(f"{k}|{v.dtype}|{tuple(v.shape)}|".encode())
        h.update(v.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def save_checkpoint(run: RunDir, system: System, hooks: Variants, games_done: int) -> None:
    """Everything needed to go on after ``games_done`` games, written atomically.

    ``state.safetensors`` is written to a temporary file and renamed, so a kill leaves
    either the previous checkpoint or the new one; its metadata holds ``games_done``,
    ``exact_world``, the hash of the config and a checksum over all of it and the tensors.
    ``state.json`` repeats ``games_done`` for people (not read back). ``hooks``: the run's
    variants, whose state (hook ``tensors``) the checkpoint carries.
    """
    t: dict[str, torch.Tensor] = {}
    for mod_name, names in STATE_TENSORS.items():
        mod = getattr(system, mod_name)
        for n in names:
            t[f"{mod_name}.{n}"] = getattr(mod, n)
        for k, v in mod.state_tensors().items():
            t[f"{mod_name}.{k}"] = v
    xr = system.xi_range
    t["xi_min"], t["xi_max"], t["xi_start"] = xr.min, xr.max, xr.start
    t["interactions"] = torch.as_tensor(system.interactions)
    t.update(hooks.tensors())  # the variants' state (none when they are off)
    exact = system.exact_world  # False once a world restarted from its seed
    for b, w in enumerate(system.worlds):
        try:
            t[f"world.{b}"] = torch.frombuffer(bytearray(w.get_state()), dtype=torch.uint8)
        except NotImplementedError:
            exact = False
    ensure_dir(run.checkpoint, run.path)
    meta = {
        "games_done": str(games_done),
        "exact_world": str(exact),
        "config_sha256": config_hash(run.path),
        "metrics_sha256": run.metrics_sha256(),
    }
    meta["sha256"] = digest(t, meta)
    atomic_save_tensors(run.checkpoint / "state.safetensors", t, meta, run.path)
    atomic_write_text(
        run.checkpoint / "state.json",
        json.dumps({"games_done": games_done, "exact_world": exact}) + "\n",
        run.path,
    )


def read_checkpoint(run_dir: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """The tensors and metadata of ``run_dir``'s checkpoint, verified: its checksum over
    tensors and metadata, the hash of config.json it was made with, finite learned
    tensors. Refused with :class:`RunError` (one line) otherwise."""
    path = Path(run_dir) / "checkpoint" / "state.safetensors"
    t, meta = load_tensors(path)
    try:
        int(meta["games_done"])
    except (KeyError, ValueError):
        raise RunError(
            f"{path}: broken checkpoint (no games_done); delete it to start over"
        ) from None
    if "sha256" not in meta:
        raise RunError(f"{path}: checkpoint without a checksum; delete it to start over")
    if meta["sha256"] != digest(t, meta):
        raise RunError(f"{path}: damaged checkpoint (checksum mismatch); delete it to start over")
    if meta.get("config_sha256") != config_hash(Path(run_dir)):
        raise RunError(
            f"{path}: config.json differs from the config this checkpoint was made with "
            "(edited?); put it back or delete checkpoint/ to start over"
        )
    return t, meta


def load_checkpoint(
    run: RunDir, system: System, hooks: Variants, trust_pickle: bool = False
) -> int:
    """Restore ``system`` and the run's variants ``hooks`` from the run's checkpoint;
    returns the number of games done.

    Refused (:class:`RunError`): a file that does not parse, a missing or wrong checksum,
    a config hash other than config.json's. A world state only unpickling could restore
    is loaded only with ``trust_pickle``; otherwise that world restarts from its seed
    (``exact_world`` false from then on)."""
    path = run.checkpoint / "state.safetensors"
    if not os.path.lexists(path):
        return 0
    t, meta = read_checkpoint(run.path)
    games_done = int(meta["games_done"])
    run.checkpoint_meta = meta
    if not 0 <= games_done <= run.cfg.games:
        raise RunError(f"{path}: games_done {games_done} outside 0..{run.cfg.games}")
    try:
        for mod_name, names in STATE_TENSORS.items():
            mod = getattr(system, mod_name)
            for n in names:
                copy_exact(getattr(mod, n), t[f"{mod_name}.{n}"], f"{mod_name}.{n}")
            prefix = f"{mod_name}."
            mod.load_state_tensors(
                {k[len(prefix) :]: v for k, v in t.items() if k.startswith(prefix)}
            )
        for name in ("min", "max", "start"):
            copy_exact(getattr(system.xi_range, name), t[f"xi_{name}"], f"xi_{name}")
        system.interactions = t["interactions"].numpy().astype(np.int64).copy()
        hooks.load_tensors(t)
        system.exact_world = meta.get("exact_world") == "True"
        for b, w in enumerate(system.worlds):
            if f"world.{b}" in t:
                state = bytes(t[f"world.{b}"].numpy().tobytes())
                try:
                    w.set_state(state)
                except UntrustedState as err:
                    print(f"biodream: note: {err}; it restarts from its seed", file=sys.stderr)
                    system.exact_world = False
    except (KeyError, RuntimeError, ValueError, TypeError, SystemError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise RunError(f"{path}: checkpoint does not match this run ({msg})") from None
    return games_done


def copy_exact(dst: torch.Tensor, src: torch.Tensor, name: str) -> None:
    """``dst.copy_(src)`` only for the same shape (copy_ would broadcast a scalar) and
    finite values; otherwise ValueError naming the tensor."""
    if tuple(src.shape) != tuple(dst.shape):
        raise ValueError(f"{name} has shape {tuple(src.shape)}, this run's is {tuple(dst.shape)}")
    if src.is_floating_point() and not bool(torch.isfinite(src).all()):
        raise ValueError(f"{name} holds NaN or infinite values")
    dst.copy_(src)


class TrainingClock:
    """``timing.json``: the wall-clock seconds spent training games ``from_game`` to
    ``games`` (the last checkpoint), summed over the sessions of a resumed run, and
    ``blocks``: [first game, games, seconds, CPU seconds] of each stretch between two
    checkpoints (CPU: this process's, all its threads), so that a run's time per game can be
    followed over the run (``biodream bench --trend``) and its cost told apart from the
    machine's load (``reproduce --status``), and
    ``code``: which code ran each start or resume of the run
    (:func:`biodream.run.provenance.provenance`) and,
    under ``world``, the files its world was made from (``World.sources``: an encoder's
    weights and their SHA-256).
    ``from_game`` is 0 unless the run began before this file existed."""

    def __init__(self, path: Path, start: int, world: dict | None = None):
        self.path, self.t0 = path, time.perf_counter()
        self.last_cpu = time.process_time()
        self.before, self.sessions, self.from_game = 0.0, 1, start
        self.blocks: list[list[float]] = []
        self.code: list[dict] = []
        self.last_game, self.last_t = start, self.t0
        if start > 0 and path.exists():
            try:
                saved = json.loads(read_text(path, TEXT_LIMIT))
                before, sessions = float(saved["seconds"]), int(saved["sessions"]) + 1
                from_game = int(saved.get("from_game", 0))
                blocks = [
                    [int(b[0]), int(b[1]), float(b[2]), float(b[3])]
                    for b in saved.get("blocks", [])
                ]
                code = [c for c in saved.get("code", []) if isinstance(c, dict)]
                if not all(map(math.isfinite, [before, *(x for b in blocks for x in b)])):
                    raise ValueError("not finite")
                self.before, self.sessions, self.from_game = before, sessions, from_game
                self.blocks = [b for b in blocks if b[0] + b[1] <= start]
                self.code = code
            except (ValueError, KeyError, TypeError, IndexError, AttributeError, RunError):
                pass  # for people only: a damaged file restarts the count from ``start``
        session = {"from_game": start, **provenance()}
        if world:
            session["world"] = world
        self.code.append(session)

    def write(self, games: int) -> None:
        now, cpu = time.perf_counter(), time.process_time()
        if games > self.last_game:
            wall, used = round(now - self.last_t, 2), round(cpu - self.last_cpu, 2)
            self.blocks.append([self.last_game, games - self.last_game, wall, used])
        self.last_game, self.last_t, self.last_cpu = games, now, cpu
        seconds = self.before + now - self.t0
        saved = {"seconds": round(seconds, 1), "games": games, "from_game": self.from_game}
        more = {"sessions": self.sessions, "blocks": self.blocks, "code": self.code}
        text = json.dumps({**saved, **more})
        atomic_write_text(self.path, text + "\n", self.path.parent)


def save_weights(run: RunDir, system: System) -> None:
    t = {}
    for mod_name, names in STATE_TENSORS.items():
        for n in names:
            t[f"{mod_name}.{n}"] = getattr(getattr(system, mod_name), n)
    t["xi_min"], t["xi_max"] = system.xi_range.min, system.xi_range.max  # where dreams start
    atomic_save_tensors(run.path / "weights.safetensors", t, root=run.path)


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of a weights file (a regular file, bounded: :func:`runs.load_tensors`);
    not checked against the run: :func:`biodream.run.trained_state.trained_tensors` does."""
    return load_tensors(path)[0]

"""The loop over games: awake game, then dreams; metrics, records, checkpoints, weights
(their formats in :mod:`biodream.run.checkpoints`).

``train(cfg, out_dir)`` runs one condition (B realizations as a batch) into a run directory
(see :mod:`biodream.run.directory`). ``train(..., resume=True)`` continues it from its last
checkpoint; since every random draw is keyed by (seed, realization, game), a resumed run
writes exactly the rows the uninterrupted run would have written.
"""

from __future__ import annotations

import math
import os
import signal
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from biodream import variants
from biodream.core.config import Config
from biodream.core.networks import STATE_TENSORS
from biodream.core.phases import GameResult, Streams, System, awake, dream, update_schedule
from biodream.core.recording import Recorder
from biodream.core.variant import Variants
from biodream.run.checkpoints import (  # noqa: F401  (re-exported: the old names stay importable here)
    TrainingClock,
    copy_exact,
    load_checkpoint,
    load_weights,
    read_checkpoint,
    save_checkpoint,
    save_weights,
)
from biodream.run.directory import INTEGER_METRICS, RunDir, RunError, lock_run, metrics_columns
from biodream.run.safe_io import memory_limit
from biodream.worlds import make_world


class TrainingDiverged(RuntimeError):
    """Weights became NaN or infinite; the last good checkpoint is kept."""


def build_run(cfg: Config) -> tuple[System, Variants]:
    """What a run of ``cfg`` steps and what changes its phases: :func:`build_system` and the
    run's variants (:func:`biodream.variants.build`), which the phases take as ``hooks``."""
    system = build_system(cfg)
    return system, variants.build(system)


def build_system(cfg: Config) -> System:
    """The B realizations of ``cfg``: worlds seeded from (seed, realization), networks (not
    the run's variants: :func:`build_run`)."""
    torch.set_flush_denormal(cfg.flush_denormal)  # process-wide; a no-op where unsupported
    streams = Streams(cfg.seed, [cfg.realization_offset + b for b in range(cfg.realizations)])
    _check_memory(cfg)
    worlds = [
        make_world(cfg.world, streams.world_seed(b), **cfg.world_options)
        for b in range(cfg.realizations)
    ]
    try:
        system = System.build(cfg, worlds[0].spec, worlds)
    except (MemoryError, RuntimeError) as err:
        if not isinstance(err, MemoryError) and "alloc" not in str(err).lower():
            raise
        msg = str(err).splitlines()[0] if str(err) else "out of memory"
        raise RunError(
            f"cannot allocate the networks ({msg}); lower agent.N/model.N or -B"
        ) from None
    return system


PIXELS = 210 * 160
"""Inputs of the random projection of ``pong-pixels`` (its F is dim x PIXELS)."""


def _check_memory(cfg: Config) -> None:
    """Refuse up front networks that cannot fit in this machine's memory (CPU): their
    B x N x N weights and Adam moments (an allocation that large would fail or swap)."""
    check_sizes(cfg)
    if not cfg.device.startswith("cpu"):
        return
    size = 4 if cfg.dtype == "float32" else 8
    need = 3 * cfg.realizations * (cfg.agent.N**2 + cfg.model.N**2) * size
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if need > have:
        raise RunError(
            f"the networks need about {need / 2**30:.0f} GiB, this machine has "
            f"{have / 2**30:.0f} GiB; lower agent.N/model.N or -B"
        )


def check_sizes(cfg: Config) -> None:
    """Every size a config sets, bounded before anything is allocated (a config read from
    a run directory is untrusted): the episode buffers of ``phases.T`` (and the other step
    counts) and the projection matrix of ``world_options.dim``, each at most
    :func:`biodream.run.safe_io.memory_limit` (half this machine's memory), else one line
    naming the setting and the limit."""
    limit = memory_limit()
    B, ph = cfg.realizations, cfg.phases
    size = 4 if cfg.dtype == "float32" else 8
    steps = ph.T + ph.T_startup + ph.T_dream + ph.T_warmup
    per_step = B * ((3 * cfg.agent.N + 2 * cfg.model.N + 64) * size + 16)
    need = {"phases.T (and the other step counts)": steps * per_step}
    dim = cfg.world_options.get("dim")
    if isinstance(dim, int) and not isinstance(dim, bool):
        n_in = PIXELS if cfg.world == "pong-pixels" else 1
        need["world_options.dim (the projection matrix)"] = B * dim * (n_in + dim) * 8
    for what, n in need.items():
        if n > limit:
            raise RunError(
                f"{what}: would allocate about {n / 2**30:.1f} GiB, over the limit of "
                f"{limit / 2**30:.1f} GiB (half this machine's memory); lower it"
            )


# ----------------------------------------------------------------------------- the loop


def game_rows(cfg: Config, system: System, game: int, res: GameResult, dream_ret) -> list[dict]:
    """One metrics.csv row per realization, the columns of :func:`runs.metrics_columns`: the
    run's own (realization, seed, game, interactions, dream_return), the rest the awake
    game's :class:`GameResult` fields of the same names."""
    B = cfg.realizations
    own = {
        "realization": cfg.realization_offset + np.arange(B),
        "seed": np.full(B, cfg.seed),
        "game": np.full(B, game),
        "interactions": system.interactions,
        "dream_return": dream_ret,
    }
    cols = {k: own[k] if k in own else getattr(res, k) for k in metrics_columns(cfg)}
    return [
        {
            k: None if v is None else int(v[b]) if k in INTEGER_METRICS else float(v[b])
            for k, v in cols.items()
        }
        for b in range(B)
    ]


def _check_finite(system: System, game: int) -> None:
    """Every learned tensor still finite. A NaN or ±inf anywhere makes the sum non-finite
    (one read pass, 20x faster than ``isfinite(w).all()``); a sum that overflowed is told
    apart by the exact test."""
    for mod_name, names in STATE_TENSORS.items():
        for n in names:
            w = getattr(getattr(system, mod_name), n)
            if not bool(torch.isfinite(w.sum())) and not bool(torch.isfinite(w).all()):
                raise TrainingDiverged(
                    f"game {game}: {mod_name}.{n} became NaN or infinite "
                    "(lower the learning rates?); the last good checkpoint is kept"
                )


def play_game(system: System, hooks: Variants, game: int, run: RunDir | None = None):
    """One awake game and its dreams (each handing the next the carry, :class:`Carry`), then
    the variants' dreams (hook ``dream_more`` of ``hooks``, the run's variants); records the
    game (and its first dream) if asked. Returns the game's result and the Σ r of its dreams
    (None: no dream)."""
    cfg, ph = system.cfg, system.cfg.phases
    records = run.records if run is not None and game in cfg.record else None
    root = run.path if run is not None else None
    rec = Recorder() if records is not None else None
    res = awake(system, hooks, game, rec)
    if rec is not None and records is not None:
        rec.save(records / f"game_{game}.npz", root)
    when = update_schedule(game, cfg)
    if not ((ph.n_dreams or hooks.more_dreams) and when.dreams):
        return res, None
    dream_ret = np.zeros(cfg.realizations)
    res.dream_env_steps = np.zeros(cfg.realizations, np.int64)
    carry = res.carry
    for k in range(ph.n_dreams):
        drec = Recorder() if records is not None and k == 0 else None
        d = dream(system, hooks, game, k, drec, carry=carry)
        carry = carry._replace(F=d.F)
        dream_ret += d.ret
        res.dream_env_steps += d.env_steps.astype(np.int64)
        if drec is not None and records is not None:
            drec.save(records / f"dream_{game}.npz", root)
    if when.learning:  # e.g. short dreams from real states (phases.dream_branch)
        hooks.dream_more(system, game, carry, res, dream_ret)
    return res, dream_ret


def train(
    cfg: Config,
    out_dir: Path,
    progress: bool = True,
    resume: bool = False,
    on_rows: Callable[[list[dict]], None] | None = None,
    trust_pickle: bool = False,
) -> Path:
    """Run (or, with ``resume``, continue) one condition into ``out_dir``; returns it.

    ``on_rows``, if given, receives each game's metrics rows (one per realization, the
    metrics.csv columns) right after they are written, e.g. a TensorBoard logger.
    Everything written is written under the run's lock (:func:`biodream.run.directory.lock_run`).
    ``trust_pickle``: save and load world states that only pickle can hold."""
    run = RunDir.create(Path(out_dir), cfg, resume=resume, write=False)
    if run.done:
        return run.path
    check_plan(cfg)
    system, hooks = build_run(cfg)  # a bad world option fails here, before anything is written
    for w in system.worlds:
        if hasattr(w, "trust_pickle"):
            w.trust_pickle = trust_pickle
    with lock_run(run.path):  # one writer per run directory
        run = RunDir.create(run.path, cfg, resume=resume, write=False)  # again, locked
        if run.done:
            return run.path
        return _play_games(run, system, hooks, progress, resume, on_rows, trust_pickle)


def check_plan(cfg: Config) -> None:
    """Refuse up front a run with no game, ``--record`` of a game it never plays, or a
    variant of the user's that is not registered (or given an unknown option)."""
    variants.check(cfg)
    if cfg.games < 1:
        raise RunError("nothing to train: games is 0 (give --games 1 or more)")
    late = [g for g in cfg.record if g >= cfg.games]
    if late:
        raise RunError(
            f"record: game(s) {', '.join(map(str, late))} beyond the run's games 0..{cfg.games - 1}"
        )


def _play_games(
    run: RunDir, system: System, hooks: Variants, progress, resume, on_rows, trust_pickle
) -> Path:
    """The games of :func:`train`, under the run's lock."""
    cfg = run.cfg
    for sub in (run.checkpoint, run.records):  # refused before any game, not after one
        if os.path.islink(sub) or (os.path.lexists(sub) and not sub.is_dir()):
            raise RunError(f"{sub}: a link or a file, not a folder; damaged run (remove it)")
    run.write_config()
    start = load_checkpoint(run, system, hooks, trust_pickle) if resume else 0
    run.truncate_metrics(start, run.checkpoint_meta.get("metrics_sha256"))
    if os.path.lexists(run.path / "DONE"):  # one that the run does not back (checked above)
        os.unlink(run.path / "DONE")
    clock = TrainingClock(run.path / "timing.json", start, system.worlds[0].sources())
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=cfg.games, initial=start, unit="game", desc=run.path.name, dynamic_ncols=True
        )
    recent: deque[float] = deque(maxlen=50)
    stop = {"now": False}

    def _interrupt(signum, frame):  # Ctrl-C / SIGTERM: finish the game, checkpoint, stop
        if stop["now"]:
            raise KeyboardInterrupt
        stop["now"] = True

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, _interrupt)
        except ValueError:  # not the main thread
            pass
    game = start
    try:
        for game in range(start, cfg.games):
            res, dream_ret = play_game(system, hooks, game, run)
            _check_finite(system, game)
            rows = game_rows(cfg, system, game, res, dream_ret)
            run.append_metrics(rows)
            if on_rows is not None:
                on_rows(rows)
            recent.append(float(np.mean(res.reward)))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(reward=f"{np.mean(recent):+.2f}")
            stopping = stop["now"]  # read once: a Ctrl-C from here on stops after the next game
            if (game + 1) % cfg.checkpoint_every == 0 or game + 1 == cfg.games or stopping:
                save_checkpoint(run, system, hooks, game + 1)
                clock.write(game + 1)
            if stopping:
                raise KeyboardInterrupt
        save_weights(run, system)
        run.mark_done()
    finally:
        if bar is not None:
            bar.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    return run.path


def finite(x: float) -> bool:
    return not (math.isnan(x) or math.isinf(x))

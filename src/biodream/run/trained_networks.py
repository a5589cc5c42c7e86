"""A trained run's networks, for the tools that read a run (the run layer above training):
:func:`trained_realization` (its config, weights and world spec), :func:`trained_system` (a
system carrying its weights), :func:`watched_game` (one real game and its dream with nothing
learning, as ``biodream dream`` and Fig 4B show them) and :func:`agent_frames` (frames of the
trained agent's games, for an encoder)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from biodream import variants
from biodream.core.config import Config
from biodream.core.networks import STATE_TENSORS
from biodream.core.phases import System, awake, dream
from biodream.core.recording import Recorder
from biodream.run.directory import RunError, read_config
from biodream.run.trained_state import trained_tensors
from biodream.run.training import build_system, check_sizes, copy_exact
from biodream.worlds import make_world
from biodream.worlds.base import WorldSpec
from biodream.worlds.encoder_training import to_gray


def trained_realization(
    run_dir: Path | str, realization: int
) -> tuple[Config, int, dict[str, torch.Tensor], WorldSpec]:
    """The config of the run in ``run_dir``, the batch index of its realization
    ``realization`` (counted as the run counts them, from ``realization_offset``), the trained
    weights (``weights.safetensors``, all realizations) and the world's spec. A missing
    directory, realization or weights file is a :class:`RunError` (one line)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunError(f"{run_dir}: no such run directory")
    cfg = read_config(run_dir)
    lo = cfg.realization_offset
    check_realization(run_dir, cfg, realization)
    path = run_dir / "weights.safetensors"
    if not os.path.lexists(path):
        raise RunError(f"{run_dir}: no trained weights (weights.safetensors): train it first")
    tensors, _ = trained_tensors(run_dir, cfg)
    check_sizes(cfg)
    world = make_world(cfg.world, 0, **cfg.world_options)
    spec = world.spec
    world.close()
    return cfg, realization - lo, tensors, spec


def trained_system(run_dir: Path, cfg: Config, first: int = 0) -> tuple[System, str]:
    """A system built from ``cfg`` (``cfg.realizations`` of them) carrying the run's trained
    weights of its realizations ``first``, ``first + 1``, ... (indices within the run), and
    the range of ξ they observed awake. Returns it and the weights' file name."""
    tensors, source = trained_tensors(Path(run_dir), read_config(Path(run_dir)))
    sl = slice(first, first + cfg.realizations)
    system = build_system(cfg)
    try:
        for mod_name, names in STATE_TENSORS.items():
            for n in names:
                key = f"{mod_name}.{n}"
                copy_exact(getattr(getattr(system, mod_name), n), tensors[key][sl], key)
        if "xi_min" in tensors:
            copy_exact(system.xi_range.min, tensors["xi_min"][sl], "xi_min")
            copy_exact(system.xi_range.max, tensors["xi_max"][sl], "xi_max")
    except (KeyError, RuntimeError, ValueError) as err:
        raise RunError(f"{run_dir}/{source}: weights do not match its config ({err})") from None
    return system, source


def agent_frames(run_dir: Path | str, n_frames: int, seed: int) -> np.ndarray:
    """``n_frames`` gray (n, H, W) uint8 frames of real games played by the trained agent of
    ``run_dir``'s realization 0 (nothing learns; the games' env seeds come from ``seed``),
    the agent steps only (no start-up frames): the states a trained agent reaches, for an
    encoder's training and held-out frames (``biodream encoder train --agent-run``)."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    one = frozen(cfg, {"realizations": 1, "record": [], "seed": seed}, n_dreams=0, n_fut=0)
    system, _ = trained_system(run_dir, one, 0)
    hooks = variants.build(system)
    out: list[np.ndarray] = []
    game = 0
    while len(out) < n_frames:
        rec = Recorder()
        awake(system, hooks, game, rec)
        out += [to_gray(f) for f in rec.steps["frame"][cfg.phases.T_startup :]]
        game += 1
    return np.stack(out[:n_frames])


def frozen(cfg: Config, top: dict, **phases) -> Config:
    """``cfg`` with nothing learning (agent and model), the top-level fields ``top`` and the
    phase fields ``phases``: how a trained run is replayed."""
    agent = {"learn_awake": False, "learn_dream": False, "start_learn": 0}
    return cfg.model_copy(
        update={
            **top,
            "agent": cfg.agent.model_copy(update={**agent, "update_every_episode": False}),
            "model": cfg.model.model_copy(update={"freeze_after": 0}),
            "phases": cfg.phases.model_copy(update=phases),
        }
    )


def watch_config(cfg: Config, realization: int) -> Config:
    """The config one realization of a trained run is watched with: one realization,
    nothing learns, no plans; the run's own dream start, a random one made the real game's
    start (so the real and the dreamed frames begin alike)."""
    dream_init = "start" if cfg.phases.dream_init == "random" else cfg.phases.dream_init
    top = {"realizations": 1, "realization_offset": realization, "record": []}
    return frozen(cfg, top, dream_init=dream_init, n_fut=0)


class WatchedGame(NamedTuple):
    """One real game and its dream by a trained realization, nothing learning."""

    cfg: Config  # the config they were played with (:func:`watch_config`)
    system: System
    source: str  # the weights' file name
    game: int  # the game's index: the run's games (one past its last)
    real: Recorder
    imagined: Recorder


def check_realization(run_dir: Path, cfg: Config, realization: int) -> int:
    """The batch index of realization ``realization`` in the run, or a one-line RunError."""
    lo = cfg.realization_offset
    if not 0 <= realization - lo < cfg.realizations:
        raise RunError(
            f"realization {realization} not in {run_dir} ({lo}..{lo + cfg.realizations - 1})"
        )
    return realization - lo


def watched_game(run_dir: Path, realization: int = 0, cfg: Config | None = None) -> WatchedGame:
    """Game G = the run's games, played and dreamed by realization ``realization``'s trained
    networks with nothing learning (the run's own dream; a random start made the game's)."""
    cfg = read_config(run_dir) if cfg is None else cfg
    b = check_realization(run_dir, cfg, realization)
    one = watch_config(cfg, realization)
    system, source = trained_system(run_dir, one, b)
    real, imagined, hooks = Recorder(), Recorder(), variants.build(system)
    carry = awake(system, hooks, cfg.games, real).carry
    dream(system, hooks, cfg.games, 0, imagined, learning=True, carry=carry)
    return WatchedGame(one, system, source, cfg.games, real, imagined)

"""``biodream dream RUN_DIR``: load a run's trained networks, play one real game, dream one
episode as the run dreams (a random start becomes that game's start: the authors' real
start stays real), and write both as frames (PNG strip + animated GIF).

Dreamed frames are the world's own drawing of the predicted ξ: paddles and ball for Pong
from RAM, the nearest real frame for the random projection, the decoder for Boxing.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import torch

from .config import Config
from .networks import STATE_TENSORS
from .phases import System, awake, dream
from .recording import Recorder
from .runs import RunError, read_config
from .safe_io import ensure_dir, save_figure, write_bytes, write_text, write_with
from .training import build_system, check_sizes, copy_exact
from .verified import trained_tensors
from .worlds import make_world
from .worlds.base import WorldSpec
from .worlds.encoder_training import to_gray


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
    if not lo <= realization < lo + cfg.realizations:
        raise RunError(
            f"realization {realization} not in this run ({lo}..{lo + cfg.realizations - 1})"
        )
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
            copy_exact(system.xi_min, tensors["xi_min"][sl], "xi_min")
            copy_exact(system.xi_max, tensors["xi_max"][sl], "xi_max")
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
    one = cfg.model_copy(
        update={
            "realizations": 1,
            "record": [],
            "seed": seed,
            "agent": cfg.agent.model_copy(
                update={
                    "learn_awake": False,
                    "learn_dream": False,
                    "start_learn": 0,
                    "update_every_episode": False,
                }
            ),
            "model": cfg.model.model_copy(update={"freeze_after": 0}),
            "phases": cfg.phases.model_copy(update={"n_dreams": 0, "n_fut": 0}),
        }
    )
    system, _ = trained_system(run_dir, one, 0)
    out: list[np.ndarray] = []
    game = 0
    while len(out) < n_frames:
        rec = Recorder()
        awake(system, game, rec)
        out += [to_gray(f) for f in rec.steps["frame"][cfg.phases.T_startup :]]
        game += 1
    return np.stack(out[:n_frames])


def watch_config(cfg: Config, realization: int) -> Config:
    """The config one realization of a trained run is watched with: one realization,
    nothing learns, no plans; the run's own dream start, a random one made the real game's
    start (so the real and the dreamed frames begin alike)."""
    one = cfg.model_copy(
        update={"realizations": 1, "realization_offset": realization, "record": []}
    )
    dream_init = "start" if one.phases.dream_init == "random" else one.phases.dream_init
    return one.model_copy(
        update={
            "agent": one.agent.model_copy(
                update={
                    "learn_awake": False,
                    "learn_dream": False,
                    "start_learn": 0,
                    "update_every_episode": False,
                }
            ),
            "model": one.model.model_copy(update={"freeze_after": 0}),
            "phases": one.phases.model_copy(update={"dream_init": dream_init, "n_fut": 0}),
        }
    )


def record_watch(run_dir: Path, out: Path, root: Path, realization: int = 0) -> int:
    """One new real game G (G = the run's games) and its dream, played by the trained
    networks of ``run_dir``'s realization ``realization`` with nothing learning (as
    ``biodream dream`` plays them), saved as a training saves a recorded game:
    ``out/records/game_<G>.npz`` and ``dream_<G>.npz``, with ``out/config.json`` (the
    config they were played with, :func:`watch_config`). Every file through
    :mod:`biodream.safe_io`, folders checked from ``root``. Returns G."""
    run_dir, out = Path(run_dir), Path(out)
    cfg = read_config(run_dir)
    lo = cfg.realization_offset
    if not 0 <= realization - lo < cfg.realizations:
        raise RunError(
            f"realization {realization} not in {run_dir} ({lo}..{lo + cfg.realizations - 1})"
        )
    one = watch_config(cfg, realization)
    system, _ = trained_system(run_dir, one, realization - lo)
    game = cfg.games
    real, imagined = Recorder(), Recorder()
    carry = awake(system, game, real).carry
    dream(system, game, 0, imagined, carry=carry)
    ensure_dir(out / "records", root)
    real.save(out / "records" / f"game_{game}.npz", root)
    imagined.save(out / "records" / f"dream_{game}.npz", root)
    write_text(out / "config.json", one.to_json() + "\n", root)
    return game


def watch_dream(
    run_dir: Path,
    out: Path | None = None,
    realization: int = 0,
    frames: int = 6,
    fps: int = 8,
    from_step: int | None = None,
) -> list[Path]:
    """Write ``dream_strip.png`` and ``dream.gif`` (real | dreamed) for one realization; the
    strip's ``frames`` are spread over the dream, or consecutive from step ``from_step``."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    if not 0 <= realization - cfg.realization_offset < cfg.realizations:
        lo = cfg.realization_offset
        raise RunError(
            f"realization {realization} not in this run ({lo}..{lo + cfg.realizations - 1})"
        )
    b = realization - cfg.realization_offset
    if from_step is not None:  # up front, before a game is played (Atari: tens of seconds)
        steps = min(cfg.phases.T, cfg.phases.T_dream + 1)  # strip frames at most
        n = max(1, min(frames, steps))
        if not 0 <= from_step <= steps - n:
            raise RunError(f"--from-step {from_step}: the strip needs steps up to {steps - n}")
    one = watch_config(cfg, realization)
    system, source = trained_system(run_dir, one, b)
    real, imagined = Recorder(), Recorder()
    carry = awake(system, cfg.games, real).carry
    dream(system, cfg.games, 0, imagined, carry=carry)
    world = system.worlds[0]
    rd = {k: np.stack(v) for k, v in real.steps.items()}
    dd = {k: np.stack(v) for k, v in imagined.steps.items()}
    start = cfg.phases.T_startup
    real_frames = list(rd["frame"][start:])
    warm = cfg.phases.T_warmup
    dream_frames = [world.draw(x) for x in dd["xi"][warm:, 0]]
    steps = min(len(real_frames), len(dream_frames))
    if from_step is not None and from_step + max(1, min(frames, steps)) > steps:
        n = max(1, min(frames, steps))
        raise RunError(f"--from-step {from_step}: the strip needs steps up to {steps - n}")
    root = Path(out) if out else run_dir
    out = Path(out) if out else run_dir / "dream"
    ensure_dir(out, root)
    paths = [
        _strip(real_frames, dream_frames, frames, out / "dream_strip.png", source, from_step),
        _gif(real_frames, dream_frames, out / "dream.gif", fps),
    ]
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        real_xi=rd["xi"][:, 0],
        dream_xi=dd["xi"][:, 0],
        dream_pi=dd["agent.pi"][:, 0],
        dream_r_hat=dd["model.r_hat"][:, 0],
    )
    paths.append(write_bytes(out / "dream_xi.npz", buf.getvalue()))
    return paths


def _rgb(frame: np.ndarray) -> np.ndarray:
    f = np.asarray(frame)
    return np.repeat(f[..., None], 3, -1) if f.ndim == 2 else f[..., :3]


def _strip(real, dreamed, n, path: Path, source: str, from_step: int | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = min(len(real), len(dreamed))
    n = max(1, min(n, steps))
    if from_step is None:
        idx = np.linspace(0, steps - 1, n).astype(int)
    elif from_step + n > steps:
        raise RunError(f"--from-step {from_step}: the strip needs steps up to {steps - n}")
    else:
        idx = np.arange(from_step, from_step + n)
    fig, axes = plt.subplots(2, n, figsize=(1.8 * n, 4.6), squeeze=False, layout="constrained")
    for i, t in enumerate(idx):
        for row, frames, name in ((0, real, "real"), (1, dreamed, "dream")):
            ax = axes[row, i]
            ax.imshow(_rgb(frames[t]), interpolation="nearest")
            ax.set_title(f"{name}, step {t}", fontsize=7)
            ax.axis("off")
    fig.suptitle(
        f"real game (top) and a dream from its start (bottom); weights: {source}", fontsize=7
    )
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return path


def _gif(real, dreamed, path: Path, fps: int) -> Path:
    from PIL import Image

    n = min(len(real), len(dreamed))
    pics = []
    for t in range(n):
        a, b = _rgb(real[t]), _rgb(dreamed[t])
        h = max(a.shape[0], b.shape[0])
        a, b = (np.pad(f, ((0, h - f.shape[0]), (0, 0), (0, 0))) for f in (a, b))
        gap = np.full((h, 4, 3), 255, np.uint8)
        pics.append(Image.fromarray(np.concatenate([a, gap, b], 1).astype(np.uint8)))

    def _write(name: str) -> None:
        pics[0].save(name, save_all=True, append_images=pics[1:], duration=1000 // fps, loop=0)

    return write_with(path, _write)

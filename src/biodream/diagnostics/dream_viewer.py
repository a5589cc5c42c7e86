"""``biodream dream RUN_DIR``: load a run's trained networks, play one real game, dream one
episode as the run dreams (a random start becomes that game's start: the authors' real
start stays real), and write both as frames (PNG strip + animated GIF).

Dreamed frames are the world's own drawing of the predicted ξ: paddles and ball for Pong
from RAM, the nearest real frame for the random projection, the decoder for Boxing.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from biodream.run.directory import RunError, read_config
from biodream.run.safe_io import ensure_dir, save_figure, write_bytes, write_text, write_with
from biodream.run.trained_networks import (  # noqa: F401  (the loaders' old home; cli and diagnose import them here)
    agent_frames,
    check_realization,
    trained_realization,
    trained_system,
    watch_config,
    watched_game,
)


def record_watch(run_dir: Path, out: Path, root: Path, realization: int = 0) -> int:
    """One new real game G (G = the run's games) and its dream, played by the trained
    networks of ``run_dir``'s realization ``realization`` with nothing learning (as
    ``biodream dream`` plays them: :func:`biodream.run.trained_networks.watched_game`), saved
    as a training
    saves a recorded game: ``out/records/game_<G>.npz`` and ``dream_<G>.npz``, with
    ``out/config.json`` (the config they were played with). Every file through
    :mod:`biodream.run.safe_io`, folders checked from ``root``. Returns G."""
    w = watched_game(Path(run_dir), realization)
    ensure_dir(Path(out) / "records", root)
    w.real.save(Path(out) / "records" / f"game_{w.game}.npz", root)
    w.imagined.save(Path(out) / "records" / f"dream_{w.game}.npz", root)
    write_text(Path(out) / "config.json", w.cfg.to_json() + "\n", root)
    return w.game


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
    check_realization(run_dir, cfg, realization)
    if from_step is not None:  # up front, before a game is played (Atari: tens of seconds)
        steps = min(cfg.phases.T, cfg.phases.T_dream + 1)  # strip frames at most
        n = max(1, min(frames, steps))
        if not 0 <= from_step <= steps - n:
            raise RunError(f"--from-step {from_step}: the strip needs steps up to {steps - n}")
    w = watched_game(run_dir, realization, cfg)
    system, source, real, imagined = w.system, w.source, w.real, w.imagined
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

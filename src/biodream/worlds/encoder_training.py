"""Collect Atari frames and train the autoencoder of a pixel world (``biodream encoder train``).

The worlds only *load* an encoder (:func:`biodream.worlds.encoders.load_encoder`); this
module is the one that makes it, so it may import the worlds and not the other way round.

Recipe (:class:`EncoderRecipe`, run by :func:`train_encoder`, what ``biodream encoder train`` runs):

- frames: gray (210, 160) uint8 screens of a random policy that holds each uniformly drawn
  action for 1..``max_repeat`` steps (frameskip 4, sticky actions 0.25), so that the boxers
  walk across the ring instead of jittering in place. Three disjoint streams of games, each
  from its own env seed: ``seed`` for training, ``seed + VAL_SEED_OFFSET`` for early stopping
  and the learning-rate schedule (validation), ``seed + TEST_SEED_OFFSET`` for the reported
  held-out metrics (test);
- inputs centred on the mean training frame (stored with the encoder), pixels in [0, 1];
  the conv arch also divides them by the std of the centred training pixels (its
  ``input_scale``, stored too) and multiplies its output by it, so that its layers see
  unit-scale signals (unscaled, it stayed at the mean frame: ratio 0.999);
- Adam (``lr``), ``ReduceLROnPlateau`` on the validation MSE (factor 0.5, patience 2),
  early stopping after ``patience`` epochs without a 0.5 % improvement, keeping the best
  epoch's weights; at most ``epochs`` epochs;
- held-out metrics on the test frames: the reconstruction MSE per pixel, the MSE of
  predicting the training mean frame for every frame, their ratio (target ≤ 0.3), and the
  dead code units (std over the test frames ≤ 1e-3 of the unit's range over the training
  frames);
- ξ scaling: per code unit min and max over the training frames (``code_min``,
  ``code_max``), stored with the encoder: the world sets xi_offset = min, xi_scale = max -
  min, so ξ_in = (ξ - offset) / scale is in [0, 1] on the training frames.

Next to the encoder: ``metrics.json`` (the held-out numbers and provenance),
``curve.png`` (train and validation MSE per epoch, the mean frame's MSE as a line) and
``reconstructions.png`` (6 test frames over their reconstructions).
"""

from __future__ import annotations

import copy
import io
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from biodream.run.provenance import provenance
from biodream.run.safe_io import save_figure, write_bytes, write_text
from biodream.worlds.atari import (
    FRAMESKIP,
    STICKY,
    act_frames,
    default_encoder_dir,
    game_of,
    make_ale,
)
from biodream.worlds.base import World, WorldError
from biodream.worlds.encoders import (
    ARCHS,
    CODE_ACTIVATIONS,
    CONFIG_FILE,
    CONV_CHANNELS,
    CONV_POOLS,
    WEIGHTS_FILE,
    AnyAutoencoder,
    Autoencoder,
    ConvAutoencoder,
    load_encoder,
    save_encoder,
)

VAL_SEED_OFFSET = 10_000
TEST_SEED_OFFSET = 20_000
MIN_FRAMES = 32
"""Fewest training frames ``train_encoder`` accepts."""
HELD_OUT_FRACTION = 0.1
"""Validation and test frames, each, as a fraction of the training frames (at least 16)."""
DEAD_STD = 1e-3
"""A code unit is dead when its std over the test frames is at most this × its range."""
STRIP_FRAMES = 6


# --------------------------------------------------------------------------- frames


def to_gray(frame: np.ndarray) -> np.ndarray:
    """A frame as gray uint8 (H, W): RGB by luminance (0.299, 0.587, 0.114), gray as is."""
    if frame.ndim == 2:
        return frame
    return (frame.astype(np.float64) @ [0.299, 0.587, 0.114]).round().astype(np.uint8)


def collect_frames(
    world: str | World, n_frames: int, seed: int, max_repeat: int = 8, sticky: float = STICKY
) -> np.ndarray:
    """``n_frames`` gray frames (n, 210, 160) uint8 of a random policy with action repeats.

    Each action is drawn uniformly from the game's minimal set and held for a number of steps
    drawn uniformly from 1..``max_repeat`` (1: a new action every step). ``world``: an Atari
    game or world name (``boxing``, ``boxing-pixels``, ``pong``, ...) run on its own ALE
    (frameskip 4, ``sticky``), or any :class:`World` (its ``frame()`` converted to gray by
    luminance). Episodes that end are reset. Policy and env are both seeded from ``seed``.
    """
    if max_repeat < 1:
        raise WorldError(f"max_repeat {max_repeat}: must be at least 1")
    rng = np.random.default_rng([seed, 1])
    left, a = 0, 0

    def pick(n_actions: int) -> int:
        nonlocal left, a
        if left == 0:
            a, left = int(rng.integers(n_actions)), int(rng.integers(1, max_repeat + 1))
        left -= 1
        return a

    if isinstance(world, str):
        env = make_ale(game_of(world), seed, sticky)
        ale, actions = env.ale, env.ale.getMinimalActionSet()
        out = np.empty((n_frames, 210, 160), np.uint8)
        for i in range(n_frames):
            act_frames(ale, actions[pick(len(actions))])
            ale.getScreenGrayscale(out[i])
            if ale.game_over():
                ale.reset_game()
        env.close()
        return out
    frames = []
    world.reset()
    for _ in range(n_frames):
        _, _, done = world.step(pick(world.spec.n_actions))
        frames.append(to_gray(world.frame()))
        if done:
            world.reset()
    return np.stack(frames)


def _as_input(frames: np.ndarray, device: str = "cpu") -> torch.Tensor:
    """uint8 frames (n, H, W) → float32 (n, H·W) in [0, 1]."""
    return torch.as_tensor(frames.reshape(len(frames), -1)).to(device).float().div_(255.0)


def mean_frame(frames: np.ndarray) -> np.ndarray:
    """The mean frame (H·W,) float32, pixels in [0, 1]."""
    total = np.zeros(frames.shape[1] * frames.shape[2], np.float64)
    for i in range(0, len(frames), 1024):
        total += frames[i : i + 1024].reshape(-1, total.size).sum(0, dtype=np.float64)
    return (total / (255.0 * max(len(frames), 1))).astype(np.float32)


def centred_std(frames: np.ndarray, mean: np.ndarray) -> float:
    """Std of the centred pixels (pixels in [0, 1]) of ``frames`` around ``mean`` (H·W,)."""
    return math.sqrt(mean_frame_mse(mean, frames))


def mean_frame_mse(mean: np.ndarray, frames: np.ndarray) -> float:
    """MSE per pixel of predicting ``mean`` (H·W,) for every frame of ``frames``."""
    m = torch.as_tensor(mean)
    total = sum(
        float(((_as_input(frames[i : i + 512]) - m) ** 2).sum()) for i in range(0, len(frames), 512)
    )
    return total / max(frames.size, 1)


# --------------------------------------------------------------------------- training


def make_autoencoder(
    arch: str,
    shape: tuple[int, int] = (210, 160),
    code: int = 36,
    hidden: tuple[int, ...] = (128, 64),
    channels: tuple[int, ...] = CONV_CHANNELS,
    code_activation: str = "linear",
    seed: int = 0,
    activation: str = "elu",
    pool: int = 1,
) -> AnyAutoencoder:
    """An untrained autoencoder of ``arch`` (paper or conv), weights drawn from ``seed``."""
    if arch not in ARCHS:
        raise WorldError(f"unknown encoder arch {arch!r} (valid: {', '.join(ARCHS)})")
    if code_activation not in CODE_ACTIVATIONS:
        raise WorldError(
            f"unknown code activation {code_activation!r} (valid: {', '.join(CODE_ACTIVATIONS)})"
        )
    gen = torch.Generator().manual_seed(seed)
    if arch == "paper":
        n_in = shape[0] * shape[1]
        return Autoencoder(n_in, hidden, code, gen, code_activation=code_activation)
    if pool not in CONV_POOLS:
        raise WorldError(f"--pool {pool}: one of {', '.join(map(str, CONV_POOLS))}")
    return ConvAutoencoder(
        shape, code, channels, gen, code_activation=code_activation, activation=activation,
        pool=pool,
    )  # fmt: skip


@torch.no_grad()
def reconstruction_mse(
    model: AnyAutoencoder, frames: np.ndarray, batch_size: int = 256, device: str = "cpu"
) -> float:
    """Mean squared error per pixel (pixels in [0, 1]) of the model on uint8 ``frames``."""
    model.eval()
    total, n = 0.0, 0
    for i in range(0, len(frames), batch_size):
        x = _as_input(frames[i : i + batch_size], device)
        total += float(((model(x) - x) ** 2).sum())
        n += x.numel()
    return total / max(n, 1)


@torch.no_grad()
def codes(model: AnyAutoencoder, frames: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """The code ξ (n, code) float64 of each frame."""
    model.eval()
    steps = range(0, len(frames), batch_size)
    out = [model.encode(_as_input(frames[i : i + batch_size])) for i in steps]
    return torch.cat(out).double().numpy()


def code_stats(model: AnyAutoencoder, frames: np.ndarray) -> dict[str, list[float]]:
    """Per code unit min, max, mean, std over ``frames``: the world's ξ scaling."""
    z = codes(model, frames)
    return {
        "code_min": z.min(0).tolist(),
        "code_max": z.max(0).tolist(),
        "code_mean": z.mean(0).tolist(),
        "code_std": z.std(0).tolist(),
    }


@dataclass(frozen=True)
class Fit:
    """How an autoencoder is fitted: ``epochs`` at most, minibatches of ``batch_size``,
    Adam at ``lr``, the shuffling seed (also the initial weights' seed), and ``patience``
    epochs without a 0.5 % improvement of the validation MSE before it stops."""

    epochs: int = 40
    batch_size: int = 64
    lr: float = 1e-3
    seed: int = 0
    patience: int = 5


def train_autoencoder(
    train: np.ndarray,
    val: np.ndarray,
    arch: str = "paper",
    fit: Fit = Fit(),  # noqa: B008 (frozen: a shared default is safe)
    *,
    progress: bool = True,
    device: str = "cpu",
    init: AnyAutoencoder | None = None,
    **model_kw: Any,
) -> tuple[AnyAutoencoder, dict[str, Any]]:
    """Train an autoencoder on uint8 frames ``train`` (n, H, W), early-stopped on ``val``.

    Inputs centred on the mean of ``train`` (conv: and divided by the std of the centred
    pixels, ``input_scale``); Adam on the pixel MSE; ``ReduceLROnPlateau``
    (factor 0.5, patience 2) on the validation MSE; stops after ``fit.patience`` epochs
    without a 0.5 % improvement and returns the best epoch's weights (on CPU) and
    ``history`` = {train_mse, val_mse, lr: per epoch, best_epoch (1-based), stopped_early}.
    ``init``: warm start from its weights; ``model_kw``: the architecture's sizes.
    """
    for name, f in (("train", train), ("val", val)):
        if f.ndim != 3 or f.dtype != np.uint8 or len(f) == 0:
            raise WorldError(f"{name} frames must be uint8 (n, H, W), got {f.dtype} {f.shape}")
    model = make_autoencoder(arch, (train.shape[1], train.shape[2]), seed=fit.seed, **model_kw)
    mean = mean_frame(train)
    model.input_mean.copy_(torch.as_tensor(mean))
    if isinstance(model, ConvAutoencoder):
        model.input_scale.fill_(max(centred_std(train, mean), 1e-6))
    if init is not None:  # warm start: its weights; centring and scaling from ``train``
        if init.sizes() != model.sizes():
            raise WorldError(f"init encoder {init.sizes()} does not match {model.sizes()}")
        buffers = {k: v for k, v in model.state_dict().items() if k.startswith("input_")}
        model.load_state_dict({**init.state_dict(), **buffers})
    model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=fit.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=2)
    gen = torch.Generator().manual_seed(fit.seed)
    history: dict[str, Any] = {"train_mse": [], "val_mse": [], "lr": []}
    best, best_state, since = math.inf, copy.deepcopy(model.state_dict()), 0
    per_epoch = math.ceil(len(train) / fit.batch_size)
    bar = tqdm(total=fit.epochs * per_epoch, desc=f"encoder {arch}", disable=not progress)
    for epoch in range(fit.epochs):
        model.train()
        order = torch.randperm(len(train), generator=gen).numpy()
        total, count = 0.0, 0
        for i in range(0, len(train), fit.batch_size):
            x = _as_input(train[np.sort(order[i : i + fit.batch_size])], device)
            loss = ((model(x) - x) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.item() * len(x)
            count += len(x)
            bar.update()
            bar.set_postfix(train=f"{total / count:.5f}", best_val=f"{best:.5f}")
        v = reconstruction_mse(model, val, device=device)
        history["train_mse"].append(total / count)
        history["val_mse"].append(v)
        history["lr"].append(opt.param_groups[0]["lr"])
        sched.step(v)
        if v < best * (1 - 5e-3):
            best, best_state, since = v, copy.deepcopy(model.state_dict()), 0
            history["best_epoch"] = epoch + 1
        else:
            since += 1
            if v < best:
                best, best_state = v, copy.deepcopy(model.state_dict())
                history["best_epoch"] = epoch + 1
        if since >= fit.patience:
            break
    bar.close()
    history["stopped_early"] = len(history["val_mse"]) < fit.epochs
    history.setdefault("best_epoch", len(history["val_mse"]))
    model.load_state_dict(best_state)
    return model.cpu().eval(), history


def held_out_metrics(model: AnyAutoencoder, train: np.ndarray, test: np.ndarray) -> dict[str, Any]:
    """Reconstruction vs mean-frame MSE on ``test`` and the dead code units (see module doc)."""
    mse = reconstruction_mse(model, test)
    base = mean_frame_mse(mean_frame(train), test)
    z_train, z_test = codes(model, train), codes(model, test)
    rng = z_train.max(0) - z_train.min(0)
    std = z_test.std(0)
    dead = [int(k) for k in np.nonzero(std <= DEAD_STD * np.maximum(rng, 1e-12))[0]]
    return {
        "mse": mse,
        "mean_frame_mse": base,
        "ratio": mse / base if base > 0 else float("nan"),
        "dead_units": dead,
        "n_dead": len(dead),
        "code_std_over_range": (std / np.maximum(rng, 1e-12)).tolist(),
        "frames": len(test),
    }


OUT_FILES = (WEIGHTS_FILE, CONFIG_FILE, "metrics.json", "curve.png", "reconstructions.png")
"""What :func:`train_encoder` writes into its ``out`` folder."""


def check_encoder_out(out: Path) -> None:
    """Refuse, in one line, an ``out`` that cannot take the encoder's files: a file, or a
    folder holding a folder where one of them belongs (a planted link is no obstacle: it
    is replaced, never written through)."""
    if os.path.lexists(out) and not out.is_dir():
        raise WorldError(f"--out {out}: a file, not a folder")
    for name in OUT_FILES:
        f = out / name
        if os.path.isdir(f) and not os.path.islink(f):
            raise WorldError(f"{f}: a folder where the encoder writes a file; remove it")


# --------------------------------------------------------------------------- pictures


def save_curve(path: Path, history: dict[str, Any], base: float, title: str) -> Path:
    """Train and validation MSE per epoch (log y), the mean frame's MSE as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.arange(1, len(history["val_mse"]) + 1)
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=120)
    ax.plot(ep, history["train_mse"], "o-", ms=3, label="train")
    ax.plot(ep, history["val_mse"], "o-", ms=3, label="validation (held-out games)")
    ax.axhline(base, color="k", ls="--", lw=1, label="mean frame (test)")
    ax.axhline(0.3 * base, color="gray", ls=":", lw=1, label="0.3 × mean frame")
    ax.axvline(history["best_epoch"], color="C2", lw=0.8, alpha=0.6)
    ax.set(xlabel="epoch", ylabel="MSE per pixel", yscale="log", title=title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        save_figure(fig, path)
    finally:
        plt.close(fig)
    return path


@torch.no_grad()
def save_strip(path: Path, model: AnyAutoencoder, frames: np.ndarray) -> Path:
    """``STRIP_FRAMES`` evenly spaced frames (top) over their reconstructions (bottom)."""
    from PIL import Image

    pick = np.linspace(0, len(frames) - 1, min(STRIP_FRAMES, len(frames))).round().astype(int)
    real = frames[pick]
    rec = model(_as_input(real)).clamp(0, 1).mul(255).round().byte().numpy()
    rec = rec.reshape(real.shape)
    gap = 4
    H, W = real.shape[1:]
    img = np.full((2 * H + gap, len(pick) * (W + gap) - gap), 255, np.uint8)
    for j in range(len(pick)):
        c = j * (W + gap)
        img[:H, c : c + W] = real[j]
        img[H + gap :, c : c + W] = rec[j]
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------- the recipe


@dataclass(frozen=True)
class EncoderRecipe:
    """How an encoder is trained (the module doc's recipe): ``biodream encoder train``'s
    options, with its defaults. ``frames`` training frames (env seed ``seed``),
    ``held_out`` validation and ``held_out`` test frames (None: 10 % of ``frames``, at
    least 16; env seeds ``seed + VAL_SEED_OFFSET`` and ``seed + TEST_SEED_OFFSET``), at most
    ``epochs`` epochs of Adam (``lr``, ``batch_size``), early stopping after ``patience``;
    the random policy holds an action 1..``max_repeat`` steps. The net: ``arch`` paper
    (fully connected, ``hidden``) or conv (``channels``, ``activation``, input ``pool``),
    a ``code``-unit code with ``code_activation``; ``init``: an encoder folder to start
    from."""

    world: str = "boxing"
    frames: int = 10_000
    epochs: int = 15
    seed: int = 0
    batch_size: int = 64
    lr: float = 1e-3
    hidden: tuple[int, ...] = (128, 64)
    code: int = 36
    code_activation: str = "linear"
    arch: str = "conv"
    channels: tuple[int, ...] = CONV_CHANNELS
    held_out: int | None = None
    patience: int = 5
    max_repeat: int = 8
    activation: str = "elu"
    pool: int = 1
    init: str | Path | None = None

    def check(self) -> tuple[str, int]:
        """Refuse, in one line (:class:`WorldError`), a recipe that cannot train; its Atari
        game and the held-out frames of each of the validation and test streams."""
        if self.frames < MIN_FRAMES:
            raise WorldError(
                f"--frames {self.frames}: too few to train an encoder (at least {MIN_FRAMES})"
            )
        if self.arch not in ARCHS:
            raise WorldError(f"unknown encoder arch {self.arch!r} (valid: {', '.join(ARCHS)})")
        if self.code_activation not in CODE_ACTIVATIONS:
            raise WorldError(
                f"unknown code activation {self.code_activation!r} "
                f"(valid: {', '.join(CODE_ACTIVATIONS)})"
            )
        if self.pool not in CONV_POOLS or (self.pool != 1 and self.arch != "conv"):
            raise WorldError(f"--pool {self.pool}: the conv arch's input pooling, one of "
                             f"{', '.join(map(str, CONV_POOLS))}")  # fmt: skip
        game = game_of(self.world)
        n_held = (
            int(self.held_out)
            if self.held_out is not None
            else max(16, round(HELD_OUT_FRACTION * self.frames))
        )
        if n_held < 1:
            raise WorldError(f"held_out {self.held_out}: at least 1 frame is needed")
        return game, n_held


def train_encoder(
    recipe: EncoderRecipe | None = None,
    out: str | Path | None = None,
    device: str = "cpu",
    progress: bool = True,
    agent: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Collect frames, train an encoder by ``recipe`` (default :class:`EncoderRecipe`),
    save it to ``out``, report: what ``biodream encoder train`` runs (``out`` None: where
    the pixel worlds look, :func:`biodream.worlds.atari.default_encoder_dir` of the arch).
    ``agent``: frames of a trained agent's games to add, ``{"run": its run dir, "train":
    (n, H, W) uint8, "test": (m, H, W) uint8}`` (from
    :func:`biodream.diagnostics.dream_viewer.agent_frames`,
    held-out games from another env seed): the train frames join the random-policy ones,
    the test frames get their own held-out metrics (``held_out_agent``). Prints and returns
    the held-out metrics (also in ``out/metrics.json`` and the encoder's metadata). Bad
    input: a one-line :class:`WorldError`.
    """
    r = recipe if recipe is not None else EncoderRecipe()
    arch, seed, init = r.arch, r.seed, r.init
    if out is None:
        out = default_encoder_dir(arch)
    game, n_held = r.check()
    if r.code_activation == "relu":
        print("note: a ReLU code can leave dead code units (--code-activation linear avoids it)")
    check_encoder_out(Path(out))  # before the (long) training, not after it
    seeds = {"train": seed, "val": seed + VAL_SEED_OFFSET, "test": seed + TEST_SEED_OFFSET}
    origin = provenance()  # the code that runs: read before the (long) training
    start = load_encoder(init)[0] if init is not None else None
    t0 = time.perf_counter()
    data = _frames(game, seeds, r.frames, n_held, r.max_repeat, agent)
    t1 = time.perf_counter()
    shape = {"hidden": r.hidden} if arch == "paper" else {"channels": r.channels, "pool": r.pool}
    model_kw: dict[str, Any] = {"code": r.code, "code_activation": r.code_activation, **shape}
    if arch != "paper":
        model_kw["activation"] = r.activation
    fit = Fit(r.epochs, r.batch_size, r.lr, seed, r.patience)
    model, history = train_autoencoder(
        data["train"],
        data["val"],
        arch,
        fit,
        progress=progress,
        device=device,
        init=start,
        **model_kw,
    )
    t2 = time.perf_counter()
    metrics = held_out_metrics(model, data["train"], data["test"])
    metrics["val_mse"] = history["val_mse"][history["best_epoch"] - 1]
    record = {
        "world": r.world,
        "game": game,
        "arch": arch,
        "sizes": model.sizes(),
        "frames": r.frames,
        "held_out_frames": n_held,
        "env_seeds": seeds,
        "seed": seed,
        **_policy(r.max_repeat, agent),
        **_training(model, history, r.epochs, r.patience, r.batch_size, r.lr),
        "init": None if init is None else str(init),
        "collect_s": round(t1 - t0, 2),
        "train_s": round(t2 - t1, 2),
    }
    if agent is not None:
        record["held_out_agent"] = held_out_metrics(model, data["train"], agent["test"])
    path = _save(out, model, record, history, metrics, origin, data)
    _report(path, model, record, history, metrics, agent)
    return metrics


def _frames(
    game: str,
    seeds: dict[str, int],
    frames: int,
    n_held: int,
    max_repeat: int,
    agent: dict[str, Any] | None,
) -> dict[str, np.ndarray]:
    """The train, val and test frames of the random policy (each stream from its seed), the
    agent's train frames added to the train frames."""
    data = {
        k: collect_frames(game, frames if k == "train" else n_held, s, max_repeat)
        for k, s in seeds.items()
    }
    if agent is not None:  # the states a trained agent reaches, beside the random policy's
        data["train"] = np.concatenate([data["train"], agent["train"]])
    return data


def _policy(max_repeat: int, agent: dict[str, Any] | None) -> dict[str, Any]:
    """The recipe's entries on where the frames come from."""
    return {
        "policy": f"uniform random actions, each held 1..{max_repeat} steps"
        + (
            ""
            if agent is None
            else f", plus {len(agent['train'])} frames of {agent['run']}'s agent"
        ),
        "agent_run": None if agent is None else str(agent["run"]),
        "agent_frames": None if agent is None else [len(agent["train"]), len(agent["test"])],
        "max_repeat": max_repeat,
        "frameskip": FRAMESKIP,
        "sticky": STICKY,
    }


def _training(
    model: AnyAutoencoder,
    history: dict[str, Any],
    epochs: int,
    patience: int,
    batch_size: int,
    lr: float,
) -> dict[str, Any]:
    """The recipe's entries on the optimisation and the input scaling."""
    return {
        "epochs_max": epochs,
        "epochs_run": len(history["val_mse"]),
        "patience": patience,
        "batch_size": batch_size,
        "optimizer": f"Adam lr {lr}",
        "lr_schedule": "ReduceLROnPlateau(factor=0.5, patience=2) on validation MSE",
        "lr": lr,
        "centring": "input - mean training frame (input_mean, stored with the weights)"
        + (
            f", divided by input_scale = {float(model.input_scale):.6g} (std of the centred "
            "training pixels, stored with the weights)"
            if isinstance(model, ConvAutoencoder)
            else ""
        ),
        "xi_scaling": "xi_offset = code_min, xi_scale = code_max - code_min (training frames)",
    }


def _save(
    out: str | Path,
    model: AnyAutoencoder,
    recipe: dict[str, Any],
    history: dict[str, Any],
    metrics: dict[str, Any],
    origin: dict[str, Any],
    data: dict[str, np.ndarray],
) -> Path:
    """The encoder with its metadata, ``metrics.json``, ``curve.png`` and
    ``reconstructions.png``; the folder they are in."""
    meta = {
        **recipe,
        "history": history,
        "held_out": metrics,
        "provenance": origin,
        **code_stats(model, data["train"]),
    }
    path = save_encoder(out, model, meta)
    write_text(
        path / "metrics.json",
        json.dumps(
            {**recipe, "held_out": metrics, "history": history, "provenance": meta["provenance"]},
            indent=2,
        ),  # fmt: skip
        path,
    )
    game, arch = recipe["game"], recipe["arch"]
    title = f"Boxing encoder ({arch})" if game == "boxing" else f"{game} encoder ({arch})"
    save_curve(path / "curve.png", history, metrics["mean_frame_mse"], title)
    save_strip(path / "reconstructions.png", model, data["test"])
    return path


def _report(
    path: Path,
    model: AnyAutoencoder,
    recipe: dict[str, Any],
    history: dict[str, Any],
    metrics: dict[str, Any],
    agent: dict[str, Any] | None,
) -> None:
    """The held-out numbers and where the files are, printed."""
    ok = metrics["ratio"] <= 0.3 and metrics["n_dead"] == 0
    print(
        f"held-out ({recipe['held_out_frames']} frames, env seed {recipe['env_seeds']['test']}): "
        f"MSE {metrics['mse']:.6f} per "
        f"pixel, mean frame {metrics['mean_frame_mse']:.6f}, ratio {metrics['ratio']:.3f} "
        f"(target <= 0.3); dead code units {metrics['n_dead']}/{model.code}; "
        f"{'targets met' if ok else 'TARGETS NOT MET'}"
    )
    if agent is not None:
        agent_metrics = recipe["held_out_agent"]
        print(
            f"held-out agent frames ({len(agent['test'])}): ratio {agent_metrics['ratio']:.3f}, "
            f"dead code units {agent_metrics['n_dead']}/{model.code}"
        )
    print(
        f"encoder ({recipe['arch']}) saved to {path}: {recipe['frames']} frames, "
        f"{recipe['epochs_run']} epochs (best {history['best_epoch']}), "
        f"train {recipe['train_s']:.0f} s; curve.png, reconstructions.png, metrics.json beside it"
    )

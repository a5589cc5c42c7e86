"""``biodream encoder train``: the autoencoder of a pixel world."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import (
    Parser,
    check_device,
    command,
    nonneg,
    positive,
    positive_float,
    set_threads,
)
from biodream.core import config as C


def add_parser(sub) -> None:
    e = command(sub, "encoder", "train the autoencoder of a pixel world")
    esub = e.add_subparsers(dest="encoder_command", metavar="ACTION", parser_class=Parser)
    esub.required = True
    et = command(esub, "train", "collect frames with a random policy and train")
    et.add_argument("--world", default="boxing", help="Atari game whose frames to encode")
    et.add_argument(
        "--out",
        default=None,
        help="where to save it (default: where the Boxing world looks, "
        "$BIODREAM_CACHE or ~/.cache/biodream, /encoders/boxing-<arch>)",
    )
    et.add_argument("--frames", type=positive, default=10_000, help="frames to collect")
    et.add_argument("--epochs", type=positive, default=15, help="at most this many epochs")
    et.add_argument("--seed", type=nonneg, default=0, help="seed of frames and weights")
    et.add_argument(
        "--arch",
        choices=["paper", "conv"],
        default="conv",
        help="conv (default): convolutional, 36-d code, standardised input, ELU (held-out MSE "
        "0.30 x the mean frame's); paper: the paper's fully connected 33600-128-64-36-64-128-33600",
    )
    et.add_argument(
        "--pool",
        type=int,
        choices=[1, 2, 4],
        default=1,
        help="conv: the encoder sees the frame averaged over pool x pool pixels (2: a 4x "
        "cheaper encoder; the decoder stays at full resolution)",
    )
    et.add_argument("--batch-size", type=positive, default=64, help="frames per Adam step")
    et.add_argument("--lr", type=positive_float, default=1e-3, help="Adam learning rate")
    et.add_argument(
        "--init", default=None, metavar="DIR", help="start from the weights of a saved encoder"
    )
    et.add_argument(
        "--agent-run",
        default=None,
        metavar="RUN_DIR",
        help="add frames of this trained run's agent playing real games (the states it reaches)",
    )
    et.add_argument(
        "--agent-frames",
        type=positive,
        default=2000,
        help="with --agent-run: agent frames for training (and 10%% more, from other games, "
        "held out)",
    )
    et.add_argument(
        "--patience", type=positive, default=5, help="early stopping: epochs without improvement"
    )
    et.add_argument(
        "--code-activation",
        choices=["relu", "linear"],
        default="linear",
        help="activation of the 36-d code layer (relu: the old encoder, whose units can die)",
    )
    et.add_argument("--device", default="cpu", help="torch device")
    _add_recipe_options(et)


def _add_recipe_options(et: argparse.ArgumentParser) -> None:
    """The recipe's finer options."""
    et.add_argument(
        "--held-out",
        type=positive,
        default=None,
        metavar="N",
        help="validation and test frames, each (default: 10%% of --frames, at least 16)",
    )
    et.add_argument(
        "--max-repeat", type=positive, default=8, help="the random policy's longest action hold"
    )
    et.add_argument(
        "--channels",
        type=channel_counts,
        default=CONV_CHANNELS,
        metavar="C1,C2,C3,C4",
        help="conv: the four channel counts (default: 8,16,32,32)",
    )
    et.add_argument(
        "--activation", choices=["elu", "relu"], default="elu", help="conv: hidden activation"
    )
    et.add_argument("--threads", type=positive, default=1, help="torch CPU threads")
    et.add_argument("--no-progress", action="store_true", help="no progress bar")


CONV_CHANNELS = (8, 16, 32, 32)
"""The conv encoder's channels (``biodream.worlds.encoders.CONV_CHANNELS``, not imported
here: it would import torch to build the parser)."""


def channel_counts(text: str) -> tuple[int, ...]:
    """``8,16,32,32`` → (8, 16, 32, 32): four positive integers."""
    try:
        counts = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 4 integers like 8,16,32,32 (got {text!r})"
        ) from None
    if len(counts) != 4 or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"expected 4 integers >= 1 (got {text!r})")
    return counts


def run(a: argparse.Namespace) -> int:
    from biodream.worlds.atari import default_encoder_dir
    from biodream.worlds.encoder_training import EncoderRecipe, train_encoder

    set_threads(a.threads)
    check_device(C.resolve(device=a.device))
    agent = None
    if a.agent_run is not None:
        from biodream.diagnostics.dream_viewer import agent_frames
        from biodream.worlds.encoder_training import TEST_SEED_OFFSET

        n_test = max(16, a.agent_frames // 10)
        agent = {
            "run": a.agent_run,
            "train": agent_frames(a.agent_run, a.agent_frames, a.seed),
            "test": agent_frames(a.agent_run, n_test, a.seed + TEST_SEED_OFFSET),
        }
    out = a.out if a.out is not None else str(default_encoder_dir(a.arch))
    recipe = EncoderRecipe(
        world=a.world,
        frames=a.frames,
        epochs=a.epochs,
        seed=a.seed,
        code_activation=a.code_activation,
        arch=a.arch,
        patience=a.patience,
        batch_size=a.batch_size,
        lr=a.lr,
        init=a.init,
        pool=a.pool,
        held_out=a.held_out,
        max_repeat=a.max_repeat,
        channels=a.channels,
        activation=a.activation,
    )
    train_encoder(recipe, out, device=a.device, progress=not a.no_progress, agent=agent)
    if Path(out).expanduser().resolve() == default_encoder_dir(a.arch).resolve():
        print(f"encoder saved in {out}  (where --world boxing-pixels looks for it)")
    else:
        print(f"encoder saved in {out}  (use: --set world_options.encoder={out})")
    return 0

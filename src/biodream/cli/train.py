"""``biodream train``: one condition, B realizations as a batch (``--resume``: continue a run)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from biodream.cli.common import (
    CONFIG_FLAGS,
    SHARED_FLAGS,
    UserError,
    add_config_flags,
    add_performance_options,
    add_tensorboard_option,
    add_what_options,
    check_device,
    condition_fields,
    flag_updates,
    formatter,
    make_config,
    tensorboard_dir,
)
from biodream.core import config as C

EXAMPLES = """\
examples:
  biodream train --preset debug --games 20 --out runs/tiny      (a tiny run, seconds)
  biodream train --preset main -B 4 --games 500 --out runs/main  (the main run, make run)
  biodream train --world gym:CartPole-v1 --games 50 --tensorboard runs/tb
  biodream train --resume runs/main                              (continue a stopped run)
"""


def add_parser(sub) -> None:
    t = sub.add_parser(
        "train",
        help="train one condition (B realizations as a batch)",
        description="Train one condition and write a run directory: config.json, "
        "metrics.csv, weights.safetensors, reward.png, records/.",
        epilog=EXAMPLES,
        formatter_class=formatter,
    )
    what = t.add_argument_group("what to run")
    add_what_options(what)
    what.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=None,
        help="continue the run in RUN_DIR from its last checkpoint",
    )
    add_config_flags(t.add_argument_group("size"), "--realizations", "--games")
    learning = t.add_argument_group("learning, dreaming and planning")
    add_config_flags(learning, *LEARNING_FLAGS)
    out = t.add_argument_group("output")
    out.add_argument("--out", default=None, help="run directory (default runs/<world>__<time>)")
    add_config_flags(out, "--record", "--checkpoint-every")
    out.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_tensorboard_option(out)
    out.add_argument(
        "--trust-pickle",
        action="store_true",
        help="save and load Gymnasium env states that only pickle can hold (loading a "
        "pickle runs its code: only for run directories you made yourself)",
    )
    add_performance_options(t.add_argument_group("performance"))


LEARNING_FLAGS = tuple(
    f.flag
    for f in CONFIG_FLAGS
    if f.flag not in (*SHARED_FLAGS, "--realizations", "--games", "--record", "--checkpoint-every")
)
"""The CONFIG_FLAGS of `train --help`'s learning group: every one not in another group."""


def _resume_config(a: argparse.Namespace, run_dir: Path) -> C.Config:
    """The saved config of ``run_dir`` for ``--resume``. Options that would change it are
    refused, naming the keys; ``--device`` and ``--checkpoint-every`` apply to this session
    (config.json keeps the saved values)."""
    from biodream.experiments.scheduling import config_differences
    from biodream.run.directory import SESSION_KEYS, read_config

    saved = read_config(run_dir)
    diffs = []
    if a.preset is not None and C.preset_base(a.preset) != saved.preset:
        diffs.append(f"preset: {saved.preset!r} -> {a.preset!r}")
    if a.out is not None and Path(a.out).resolve() != run_dir.resolve():
        diffs.append(f"out: {str(run_dir)!r} -> {a.out!r}")
    # a derived preset (main) is its base with keys set: they must be the saved ones too
    named = C.revise(saved, updates=C.preset_updates(a.preset))
    wanted = C.revise(named, list(a.overrides), flag_updates(a), **condition_fields(a))
    diffs += config_differences(saved, wanted, SESSION_KEYS)
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; ... ({len(diffs)} in all)" if len(diffs) > 4 else "")
        raise UserError(
            f"--resume continues the saved config; these options would change it: {shown}"
        )
    return saved.model_copy(update={k: getattr(wanted, k) for k in SESSION_KEYS})


def run(a: argparse.Namespace) -> int:
    from biodream.worlds import WORLDS

    if a.resume:
        run_dir = Path(a.resume)
        cfg = _resume_config(a, run_dir)
    else:
        cfg = make_config(a)
        if cfg.world not in WORLDS and not cfg.world.startswith("gym:"):
            raise UserError(f"unknown world {cfg.world!r} (valid: {', '.join(WORLDS)})")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run_dir = Path(a.out) if a.out else Path("runs") / f"{cfg.world.replace(':', '-')}__{stamp}"
    check_device(cfg)
    from biodream.api import train  # the public API: what a notebook's biodream.train does

    t0 = time.time()
    run = train(
        cfg,
        run_dir,
        progress=not a.no_progress,
        resume=bool(a.resume),
        tensorboard=tensorboard_dir(a),  # one folder per run, named as the run directory
        threads=a.threads,
        trust_pickle=a.trust_pickle,
        own_world=_names_world(a, cfg),
    )
    took = time.time() - t0
    print(f"run directory: {run.path}  ({took:.1f} s)")
    if (run.path / "reward.png").exists():
        print(f"reward plot:   {run.path / 'reward.png'}")
    _summary(run)
    return 0


def _names_world(a: argparse.Namespace, cfg: C.Config) -> bool:
    """Whether the world came from this command line (a new run, or ``--resume`` with
    ``--world`` or ``--set world=`` naming the saved one): only then is a
    ``gym:<module>:<EnvId>`` module imported from the current folder
    (:func:`biodream.worlds.gym_world.user_named`)."""
    if not a.resume:
        return True
    given = [
        o.partition("=")[2].strip() for o in a.overrides if o.partition("=")[0].strip() == "world"
    ]
    return cfg.world in (a.world, *given)


def _summary(run) -> None:
    """The mean reward of the first and last k games (k: a quarter of them, at most 50)."""
    from biodream.experiments.curve_stats import StatsError

    try:
        reward = run.metrics.reward
    except StatsError:  # no complete game yet
        return
    k = max(1, min(50, reward.shape[1] // 4 or 1))
    first, last = reward[:, :k].mean(), reward[:, -k:].mean()
    print(f"mean reward: first {k} games {first:+.3f}, last {k} games {last:+.3f}")

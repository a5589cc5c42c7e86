"""The ``biodream`` command line: a thin layer over the library.

Every user error (unknown world, bad value, broken file) ends in one line on stderr and
exit code 2; nothing already written is changed.
"""

from __future__ import annotations

import argparse
import errno
import functools
import json
import os
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pydantic.fields import FieldInfo

from . import config as C
from .safe_io import ensure_dir, write_text


class UserError(Exception):
    """An error to show as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise UserError(f"{self.prog}: {message}")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: X)" only where the help does not already say what the default is
    and there is one to show (not None, not a flag's False)."""

    def _get_help_string(self, action):
        text = action.help or ""
        nothing = action.default is None or action.default is False or action.default == []
        if "default" in text or nothing or action.default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


def _formatter(prog):
    return _HelpFormatter(prog, max_help_position=32, width=100)


def _names(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def _records(text: str) -> list[int]:
    try:
        games = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected games like 0,25 (got {text!r})") from None
    if any(g < 0 for g in games):
        raise argparse.ArgumentTypeError("record games must be >= 0")
    return games


def _nonneg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer (got {text!r})") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {v})")
    return v


def _positive(text: str) -> int:
    v = _nonneg(text)
    if v == 0:
        raise argparse.ArgumentTypeError("must be >= 1 (got 0)")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number (got {text!r})") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {text})")
    return v


@dataclass(frozen=True)
class ConfigFlag:
    """A flag that sets config keys: ``--games 3`` is ``--set games=3``. Its help is the
    key's field description (`biodream params`) and its default the presets' value."""

    flag: str
    keys: tuple[str, ...]
    type: Callable[[str], Any] | None = None
    """Converter of the flag's value (None: a string, or one of the key's Literal choices)."""
    value: Any = None
    """Not None: a switch (store_true) that sets every key to this value."""
    short: str | None = None
    metavar: str | None = None

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


CONFIG_FLAGS: tuple[ConfigFlag, ...] = (
    ConfigFlag("--realizations", ("realizations",), _positive, short="-B"),
    ConfigFlag("--games", ("games",), _nonneg),
    ConfigFlag("--dreams", ("phases.n_dreams",), _nonneg),
    ConfigFlag("--plan", ("phases.n_fut",), _nonneg, metavar="N_FUT"),
    ConfigFlag("--dream-init", ("phases.dream_init",)),
    ConfigFlag("--start-learn", ("agent.start_learn",), _nonneg),
    ConfigFlag("--no-awake-learning", ("agent.learn_awake",), value=False),
    ConfigFlag("--no-dream-learning", ("agent.learn_dream",), value=False),
    ConfigFlag("--freeze-model-after", ("model.freeze_after",), _nonneg, metavar="K"),
    ConfigFlag("--stochastic", ("agent.stochastic", "model.stochastic"), value=True),
    ConfigFlag("--online-agent", ("agent_fast",), value=False),
    ConfigFlag("--record", ("record",), _records, metavar="G1,G2"),
    ConfigFlag("--checkpoint-every", ("checkpoint_every",), _positive),
    ConfigFlag("--seed", ("seed",), _nonneg),
    ConfigFlag("--dtype", ("dtype",)),
)
"""Every flag that is a config key, in the order `train --help` lists them (--seed and
--dtype with the options every config-building command shares)."""

_FLAGS = {f.flag: f for f in CONFIG_FLAGS}
_SHARED_FLAGS = ("--seed", "--dtype")


def field_info(key: str) -> FieldInfo:
    """The pydantic field of a dotted config key (``model.lr_W``)."""
    model: Any = C.Config
    *parents, name = key.split(".")
    for part in parents:
        model = model.model_fields[part].annotation
    return model.model_fields[name]


def _get(cfg: Any, key: str) -> Any:
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


@functools.cache
def _presets() -> dict[str, C.Config]:
    return {name: C.resolve(name) for name in C.PRESETS}


def _show(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return ",".join(str(v) for v in value) or "none"
    return str(value)


def _preset_default(keys: tuple[str, ...]) -> str:
    """The keys' value in every preset: one value, or each preset's where they differ."""
    per = {
        n: "/".join(dict.fromkeys(_show(_get(c, k)) for k in keys)) for n, c in _presets().items()
    }
    if len(set(per.values())) == 1:
        return next(iter(per.values()))
    return "from the preset: " + ", ".join(f"{n} {v}" for n, v in per.items())


def _flag_help(f: ConfigFlag) -> str:
    desc = field_info(f.keys[0]).description or ""
    if f.value is not None:
        sets = ", ".join(f"{k}={_show(f.value)}" for k in f.keys)
        text = f"sets {sets}: {desc} (without the flag: {_preset_default(f.keys)})"
    else:
        text = f"{desc}; sets {f.keys[0]} (default: {_preset_default(f.keys)})"
    return text.replace("%", "%%")


def add_config_flags(p: argparse.ArgumentParser, *flags: str) -> None:
    """Add the CONFIG_FLAGS named (all when none are): a value flag's default is None (the
    preset's value stands), a switch's False."""
    for f in [_FLAGS[name] for name in flags] if flags else CONFIG_FLAGS:
        names = [f.flag] if f.short is None else [f.flag, f.short]
        if f.value is not None:
            p.add_argument(*names, action="store_true", help=_flag_help(f))
            continue
        ann = field_info(f.keys[0]).annotation
        choices = list(get_args(ann)) if get_origin(ann) is Literal else None
        p.add_argument(
            *names,
            type=f.type if f.type is not None else str,  # argparse's default is str
            choices=choices,
            default=None,
            metavar=f.metavar,
            help=_flag_help(f),
        )


def _flag_overrides(a: argparse.Namespace) -> list[str]:
    """The ``--set`` equivalents of the CONFIG_FLAGS given to ``biodream train`` (reproduce's
    --games and -B are the panel's, not these)."""
    out = []
    for f in CONFIG_FLAGS:
        given = getattr(a, f.dest, None)
        if given is None or given is False:
            continue
        value = given if f.value is None else f.value
        out += [f"{k}={json.dumps(value)}" for k in f.keys]
    return out


def add_tensorboard_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--tensorboard",
        metavar="DIR",
        default=None,
        help="also log each game's metrics as TensorBoard scalars, as SB3 and CleanRL name "
        "them (charts/episodic_return, ...; step = interactions), one folder per run in DIR "
        "(pip install tensorboard)",
    )


def _tensorboard(a: argparse.Namespace) -> Path | None:
    """``--tensorboard DIR``, once the package is known to be there (one-line error)."""
    if not getattr(a, "tensorboard", None):
        return None
    from .interop import need

    need("torch.utils.tensorboard", "tensorboard", "tensorboard")
    return Path(a.tensorboard)


def add_condition_options(p: argparse.ArgumentParser, *, world: bool = True) -> None:
    """Options shared by commands that build a Config."""
    if world:
        p.add_argument(
            "--world", default=None, help="world to play (see `biodream worlds`); default pong-ram"
        )
    p.add_argument(
        "--preset",
        default=None,
        help=f"parameter preset: {', '.join(C.PRESETS)} (default: {C.DEFAULT_PRESET})",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any parameter, e.g. --set model.lr_W=0.002 (repeatable; "
        "see `biodream params`)",
    )
    add_config_flags(p, "--seed")
    p.add_argument("--device", default=None, help="torch device: cpu, cuda, cuda:1")
    add_config_flags(p, "--dtype")
    p.add_argument(
        "--threads", type=_positive, default=None, help="torch CPU threads (default: 1 per process)"
    )


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """Where the trainings of a command that runs many run (see biodream.parallel)."""
    p.add_argument(
        "--jobs",
        "-j",
        type=_positive,
        default=None,
        help="parallel trainings (default: all cores; with --backend ray, the cluster's CPUs)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="local processes, or Ray tasks (pip install 'biodream[ray]')",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to use, e.g. auto or HOST:6379 (default: a local Ray instance)",
    )


def _command(sub, name: str, help: str, description: str | None = None):
    return sub.add_parser(name, help=help, description=description, formatter_class=_formatter)


def _train_parser(sub) -> None:
    t = _command(
        sub,
        "train",
        "train one condition (B realizations as a batch)",
        "Train one condition and write a run directory: config.json, metrics.csv, "
        "weights.safetensors, reward.png, records/.",
    )
    add_config_flags(t, *[f.flag for f in CONFIG_FLAGS if f.flag not in _SHARED_FLAGS])
    t.add_argument("--out", default=None, help="run directory (default runs/<world>__<time>)")
    t.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=None,
        help="continue the run in RUN_DIR from its last checkpoint",
    )
    t.add_argument(
        "--trust-pickle",
        action="store_true",
        help="save and load Gymnasium env states that only pickle can hold (loading a "
        "pickle runs its code: only for run directories you made yourself)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_tensorboard_option(t)
    add_condition_options(t)


def _reproduce_parser(sub) -> None:
    r = _command(
        sub,
        "reproduce",
        "run every condition of a paper panel and draw it",
        "Run a panel's protocol (skipping conditions already "
        "complete in --out, resuming unfinished ones, copying conditions another "
        "panel already ran with the same config), then draw its figure and "
        "statistics. Several panels share one pool of --jobs workers, longest "
        "trainings first. `biodream list` shows the panels.",
    )
    r.add_argument(
        "panel",
        nargs="+",
        help="panel name(s), e.g. fig2c, or `all` (see `biodream list`)",
    )
    r.add_argument(
        "--realizations",
        "-B",
        type=_positive,
        default=None,
        help="realizations per condition (default: the panel's, 10)",
    )
    r.add_argument(
        "--games",
        type=_nonneg,
        default=None,
        help="games per realization (default: the panel's, 2000)",
    )
    r.add_argument(
        "--out",
        default=None,
        help="directory of the panel's runs (default runs/<panel>); "
        "with several panels, the directory that holds one folder per panel (default runs)",
    )
    r.add_argument(
        "--no-reuse",
        action="store_true",
        help="train every condition here: never copy a finished run with the same config from "
        "another panel's folder beside --out (conditions two panels of this command share "
        "still train once)",
    )
    r.add_argument(
        "--only",
        type=_names,
        default=[],
        metavar="COND[,COND]",
        help="run only these conditions (labels or directory names, e.g. planning-n-fut-2)",
    )
    r.add_argument(
        "--skip", type=_names, default=[], metavar="COND[,COND]", help="do not run these conditions"
    )
    r.add_argument(
        "--order",
        choices=["longest", "listed"],
        default="longest",
        help="which trainings start first: the longest (the pool ends soonest), or the "
        "panels' and their conditions' order as given (the studies list their controls first, "
        "so pairs finish together when a pool must stop before the end)",
    )
    r.add_argument(
        "--status",
        action="store_true",
        help="train nothing: show how far each condition is in --out (done, running, stopped, "
        "games, hours trained, an estimate of the hours of one core left at its recent CPU pace)",
    )
    r.add_argument("--json", action="store_true", help="with --status: print it as JSON")
    add_backend_options(r)
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_tensorboard_option(r)
    add_condition_options(r, world=False)


def _sweep_parser(sub) -> None:
    w = _command(
        sub,
        "sweep",
        "train every point of a parameter grid",
        "Train one run per point of the cartesian product of the --grid values, "
        "into OUT/<key=value__...>/ (skipping points already done with the same config, "
        "resuming unfinished ones), then print each point's final reward (and write "
        "OUT/summary.csv).",
    )
    w.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=V1,V2",
        help="a parameter and its values, e.g. --grid model.lr_W=0.001,0.002 "
        "(repeatable: the cartesian product)",
    )
    add_config_flags(w, "--realizations", "--games")
    w.add_argument("--out", default="runs/sweep", help="directory of the sweep's runs")
    add_backend_options(w)
    w.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_tensorboard_option(w)
    add_condition_options(w)


def _figure_parser(sub) -> None:
    f = _command(sub, "figure", "redraw a panel from its saved runs")
    f.add_argument("panel", help="panel name (see `biodream list`)")
    f.add_argument("dir", help="the --out directory of `biodream reproduce`")


def add_json_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json", action="store_true", help="print the table as JSON (for scripts and notebooks)"
    )


def _jsonable(x: Any) -> Any:
    """Plain JSON data: dataclasses and dicts walked, numpy arrays as lists, NaN as null."""
    import dataclasses
    import math

    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    if isinstance(x, dict):
        return {" vs ".join(k) if isinstance(k, tuple) else str(k): _jsonable(v)
                for k, v in x.items()}  # fmt: skip
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return _jsonable(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def _print_json(data: Any) -> None:
    print(json.dumps(_jsonable(data), indent=1))


def _list_parser(sub) -> None:
    lp = _command(sub, "list", "the paper's panels and what each reproduces")
    add_json_option(lp)


def _bench_parser(sub) -> None:
    b = _command(sub, "bench", "measure where the time goes")
    b.add_argument("--world", default="pong-ram", help="world to time")
    b.add_argument("--batches", default="1,10", help="batch sizes B to time, comma-separated")
    b.add_argument("--games", type=_positive, default=3, help="games timed per measurement")
    b.add_argument("--large", default="2000,4000", help="large N to time (empty: none)")
    b.add_argument("--no-oracle", action="store_true", help="skip the numpy oracle timing")
    b.add_argument("--device", default="cpu", help="torch device")
    b.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    b.add_argument("--threads", type=_positive, default=1, help="torch CPU threads")
    b.add_argument("--out", default=None, help="also write the report to this file")
    b.add_argument(
        "--trend",
        metavar="RUN_DIR",
        default=None,
        help="instead: a run's time per game as it ran (timing.json) and, measured now, "
        "game 100 from fresh weights against the state of its checkpoint",
    )


def _dream_parser(sub) -> None:
    d = _command(
        sub,
        "dream",
        "watch a trained run dream: real vs dreamed frames",
        "Load the trained networks of RUN_DIR, play one real game, "
        "dream one episode from its start, write a PNG strip and a GIF.",
    )
    d.add_argument("run_dir", help="a run directory of `biodream train`")
    d.add_argument("--realization", type=_nonneg, default=0, help="which realization")
    d.add_argument("--frames", type=_positive, default=6, help="frames in the PNG strip")
    d.add_argument(
        "--from-step",
        type=_nonneg,
        default=None,
        metavar="T",
        help="the strip shows consecutive steps T, T+1, ... of both rows (Fig 4B: --frames 3); "
        "default: frames spread over the whole dream",
    )
    d.add_argument("--out", default=None, help="output folder (default RUN_DIR/dream)")


def _diagnose_parser(sub) -> None:
    dg = _command(
        sub,
        "diagnose",
        "what a dream teaches: model horizon, dream reward, gradient alignment",
        "Load the trained networks of RUN_DIR and, with learning off, play fresh "
        "real games, dreams of each start (random, start, real) and plans (n_fut 1, 4, 8): "
        "writes horizon.csv, dreams.csv, alignment.csv and diagnose.png to RUN_DIR/diagnose.",
    )
    dg.add_argument("run_dir", help="a run directory of `biodream train`")
    dg.add_argument(
        "--games", type=_positive, default=None,
        help="real games per realization (default 100; 10 with --counterfactual)",
    )  # fmt: skip
    dg.add_argument("--horizon", type=_positive, default=50, help="open-loop steps k")
    dg.add_argument(
        "--plans", default="1,4,8", help="planning horizons n_fut to compare (comma-separated)"
    )
    dg.add_argument("--out", default=None, help="output folder (default RUN_DIR/diagnose)")
    dg.add_argument(
        "--counterfactual",
        action="store_true",
        help="instead: what the model knows of the counterfactual (issue 25): from real states "
        "of fresh games (emulator cloned), each action then the policy for k steps in the "
        "emulator and in the model; writes counterfactual.csv/.npz (--games default 10)",
    )
    dg.add_argument(
        "--ks", default="1,5,10,20", help="--counterfactual: policy steps k after the action"
    )
    dg.add_argument(
        "--every", type=_positive, default=10, help="--counterfactual: a start every N agent steps"
    )
    dg.add_argument("--no-progress", action="store_true", help="no progress bar")


def _compare_parser(sub) -> None:
    cp = _command(
        sub,
        "compare",
        "the statistics of any conditions side by side (final reward, AUC, Mann-Whitney)",
        "Read the metrics of each LABEL=RUN_DIR (a run directory, or a condition "
        "folder of `reproduce`) and print the table of `reproduce`'s stats.txt for them, with "
        "two-sided Mann-Whitney U p-values on the per-realization AUC between every pair.",
    )
    cp.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR", help="conditions to compare")
    cp.add_argument("--out", default=None, help="also write stats.csv and stats.txt here")
    cp.add_argument(
        "--against",
        default=None,
        metavar="LABEL",
        help="also test every other condition against this one: AUC from --from-game, mean "
        "and Hodges-Lehmann shifts (95%% CI), one-sided Mann-Whitney, Holm (contrasts.txt)",
    )
    cp.add_argument(
        "--from-game", type=_nonneg, default=50, help="first game of the contrasts' AUC"
    )
    add_json_option(cp)


def _encoder_parser(sub) -> None:
    e = _command(sub, "encoder", "train the autoencoder of a pixel world")
    esub = e.add_subparsers(dest="encoder_command", metavar="ACTION", parser_class=_Parser)
    esub.required = True
    et = _command(esub, "train", "collect frames with a random policy and train")
    et.add_argument("--world", default="boxing", help="Atari game whose frames to encode")
    et.add_argument(
        "--out",
        default=None,
        help="where to save it (default: where the Boxing world looks, "
        "$BIODREAM_CACHE or ~/.cache/biodream, /encoders/boxing-<arch>)",
    )
    et.add_argument("--frames", type=_positive, default=10_000, help="frames to collect")
    et.add_argument("--epochs", type=_positive, default=15, help="at most this many epochs")
    et.add_argument("--seed", type=_nonneg, default=0, help="seed of frames and weights")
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
    et.add_argument("--batch-size", type=_positive, default=64, help="frames per Adam step")
    et.add_argument("--lr", type=_positive_float, default=1e-3, help="Adam learning rate")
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
        type=_positive,
        default=2000,
        help="with --agent-run: agent frames for training (and 10%% more, from other games, "
        "held out)",
    )
    et.add_argument(
        "--patience", type=_positive, default=5, help="early stopping: epochs without improvement"
    )
    et.add_argument(
        "--code-activation",
        choices=["relu", "linear"],
        default="linear",
        help="activation of the 36-d code layer (relu: the old encoder, whose units can die)",
    )
    et.add_argument("--device", default="cpu", help="torch device")


def _params_parser(sub) -> None:
    _command(sub, "params", "list every parameter with its preset values")


def _worlds_parser(sub) -> None:
    _command(sub, "worlds", "list the worlds")


def _presets_parser(sub) -> None:
    _command(sub, "presets", "list the presets: what each follows and what it leaves out")


def _export_parser(sub) -> None:
    x = _command(
        sub,
        "export",
        "export a trained run's modules (NIR graphs for neuromorphic tools)",
        "Write the agent and the world model of one realization as NIR graphs "
        "(agent.nir, model.nir); what NIR cannot express is in each graph's metadata and "
        "docs/interop.md.",
    )
    x.add_argument("run_dir", help="a run directory of `biodream train`")
    x.add_argument("--format", default="nir", help="export format: nir")
    x.add_argument("--realization", type=_nonneg, default=0, help="which realization")
    x.add_argument("--out", default=None, help="output folder (default RUN_DIR/nir)")


def _stats_parser(sub) -> None:
    s = _command(
        sub,
        "stats",
        "cost of a run: spikes, synaptic operations, memory, energy estimate",
        "Spikes and synaptic operations per step and per game (awake, dream, "
        "planning) from metrics.csv and config.json, memory, and an energy estimate at "
        "23.6 pJ per SynOp (Loihi); prints a table and writes RUN_DIR/cost.json.",
    )
    s.add_argument("run_dir", help="a run directory of `biodream train`")
    s.add_argument("--out", default=None, help="JSON file to write (default RUN_DIR/cost.json)")
    add_json_option(s)


_PARSERS = (
    _train_parser,
    _reproduce_parser,
    _sweep_parser,
    _figure_parser,
    _list_parser,
    _bench_parser,
    _dream_parser,
    _diagnose_parser,
    _compare_parser,
    _encoder_parser,
    _params_parser,
    _worlds_parser,
    _presets_parser,
    _export_parser,
    _stats_parser,
)
"""One builder per command, in the order `biodream --help` lists them."""


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="biodream",
        formatter_class=_formatter,
        description=(
            "Dreaming and planning in recurrent spiking networks (Capone & Paolucci): "
            "an agent and a world model of LIF neurons learning online with local rules."
        ),
    )
    from . import __version__

    p.add_argument("--version", action="version", version=f"biodream {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for add in _PARSERS:
        add(sub)
    return p


def _make_config(a: argparse.Namespace) -> C.Config:
    return C.resolve(
        C.DEFAULT_PRESET if a.preset is None else a.preset,
        _flag_overrides(a) + list(a.overrides),
        **_fields(a),
    )


def _fields(a: argparse.Namespace) -> dict:
    """The config keys of the shared options that are not CONFIG_FLAGS."""
    return {k: getattr(a, k) for k in ("world", "device")}


def _resume_config(a: argparse.Namespace, run_dir: Path) -> C.Config:
    """The saved config of ``run_dir`` for ``--resume``. Options that would change it are
    refused, naming the keys; ``--device`` and ``--checkpoint-every`` apply to this session
    (config.json keeps the saved values)."""
    from .runs import SESSION_KEYS, read_config
    from .scheduling import config_differences

    saved = read_config(run_dir)
    diffs = []
    if a.preset is not None and a.preset != saved.preset:
        diffs.append(f"preset: {saved.preset!r} -> {a.preset!r}")
    if a.out is not None and Path(a.out).resolve() != run_dir.resolve():
        diffs.append(f"out: {str(run_dir)!r} -> {a.out!r}")
    data = C._merge(
        saved.model_dump(mode="json"), {k: v for k, v in _fields(a).items() if v is not None}
    )
    wanted = C.build_config(C.apply_overrides(data, _flag_overrides(a) + list(a.overrides)))
    diffs += config_differences(saved, wanted, SESSION_KEYS)
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; ... ({len(diffs)} in all)" if len(diffs) > 4 else "")
        raise UserError(
            f"--resume continues the saved config; these options would change it: {shown}"
        )
    return saved.model_copy(update={k: getattr(wanted, k) for k in SESSION_KEYS})


def _check_device(cfg: C.Config) -> None:
    import torch

    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {cfg.device!r} asked for but CUDA is not available here")
    if cfg.device.startswith("mps") and not torch.backends.mps.is_available():
        raise UserError(f"device {cfg.device!r} asked for but MPS is not available here")


def _threads(n: int | None) -> None:
    import torch

    torch.set_num_threads(n or 1)


def cmd_train(a: argparse.Namespace) -> int:
    from .training import train
    from .worlds import WORLDS

    _threads(a.threads)
    if a.resume:
        run_dir = Path(a.resume)
        cfg = _resume_config(a, run_dir)
    else:
        cfg = _make_config(a)
        if cfg.world not in WORLDS and not cfg.world.startswith("gym:"):
            raise UserError(f"unknown world {cfg.world!r} (valid: {', '.join(WORLDS)})")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run_dir = Path(a.out) if a.out else Path("runs") / f"{cfg.world.replace(':', '-')}__{stamp}"
    _check_device(cfg)
    logger = None
    if a.tensorboard:
        from .interop.tensorboard import TensorBoardLogger

        if os.path.lexists(a.tensorboard) and not Path(a.tensorboard).is_dir():
            raise UserError(f"--tensorboard {a.tensorboard}: not a folder")
        # one folder per run, named as the run directory (as reproduce and sweep name theirs)
        logger = TensorBoardLogger(Path(a.tensorboard) / run_dir.resolve().name, cfg, run_dir)
    t0 = time.time()
    path = train(
        cfg,
        run_dir,
        progress=not a.no_progress,
        resume=bool(a.resume),
        trust_pickle=a.trust_pickle,
        on_rows=logger,
    )
    if logger is not None:
        logger.close()
    took = time.time() - t0
    plot = _reward_plot(path)
    print(f"run directory: {path}  ({took:.1f} s)")
    if plot:
        print(f"reward plot:   {plot}")
    _summary(path)
    return 0


def _reward_plot(run_dir: Path) -> Path:
    from .figures import plot_run  # matplotlib: imported only when a run is drawn

    return plot_run(run_dir)


def _summary(run_dir: Path) -> None:
    import csv

    import numpy as np

    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    games = sorted({int(r["game"]) for r in rows})
    k = max(1, min(50, len(games) // 4 or 1))
    first = [float(r["reward"]) for r in rows if int(r["game"]) in games[:k]]
    last = [float(r["reward"]) for r in rows if int(r["game"]) in games[-k:]]
    print(
        f"mean reward: first {k} games {np.mean(first):+.3f}, last {k} games {np.mean(last):+.3f}"
    )


def cmd_params(a: argparse.Namespace) -> int:
    rows = []
    cfgs = _presets()
    for key in C.known_keys():
        vals = [str(_get(cfgs[n], key)) for n in C.PRESETS]
        rows.append((key, *vals, field_info(key).description or ""))
    head = ("parameter", *C.PRESETS, "meaning")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head) - 1)]
    for r in [head, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths, strict=False)) + "  " + r[-1])
    return 0


def cmd_presets(a: argparse.Namespace) -> int:
    for name, text in C.PRESET_NOTES.items():
        default = " (default)" if name == C.DEFAULT_PRESET else ""
        print(f"{name}{default}\n" + textwrap.fill(text, 96, initial_indent="  ",
                                                     subsequent_indent="  "))  # fmt: skip
    return 0


def cmd_worlds(a: argparse.Namespace) -> int:
    from .worlds import WORLDS

    for name, desc in WORLDS.items():
        print(f"{name:16s} {desc}")
    return 0


def _jobs(a: argparse.Namespace) -> int:
    if a.address and a.backend != "ray":
        raise UserError("--address needs --backend ray")
    if a.jobs:
        return a.jobs
    if a.backend == "ray":
        from .parallel import ray_cpus

        return ray_cpus(a.address)
    return os.cpu_count() or 1


def cmd_reproduce(a: argparse.Namespace) -> int:
    from .experiments import run_panels
    from .panels import PANELS, ExperimentError, get_panel, select_conditions

    names = (
        [n for n, p in PANELS.items() if p.paper]
        if a.panel == ["all"]
        else list(dict.fromkeys(a.panel))
    )
    panels = select_conditions([get_panel(n) for n in names], a.only, a.skip)
    if not panels:
        raise ExperimentError("--only/--skip left no condition to run")
    _threads(a.threads)
    if a.device:
        _check_device(C.resolve(device=a.device))
    extra = list(a.overrides)
    if a.seed is not None:
        extra.append(f"seed={a.seed}")
    if a.dtype:
        extra.append(f"dtype={a.dtype}")
    if len(panels) == 1:
        outs = [Path(a.out) if a.out else Path("runs") / panels[0].name]
    else:
        outs = [Path(a.out or "runs") / p.name for p in panels]
    if a.status:
        from .experiments import format_status, panel_status

        if a.json:
            _print_json({p.name: panel_status(p, out) for p, out in zip(panels, outs, strict=True)})
            return 0
        for p, out in zip(panels, outs, strict=True):
            print(format_status(p, out, panel_status(p, out)))
        return 0
    t0 = time.time()
    run_panels(
        list(zip(panels, outs, strict=True)),
        None if a.no_reuse else outs[0].parent,
        realizations=a.realizations,
        games=a.games,
        preset=a.preset,  # None: each panel's own preset, else the default
        extra_overrides=extra,
        jobs=_jobs(a),
        device=a.device or "cpu",
        progress=not a.no_progress,
        backend=a.backend,
        address=a.address,
        tensorboard=_tensorboard(a),
        order=a.order,
    )
    for p, out in zip(panels, outs, strict=True):
        print(f"{p.name}: figures and stats in {out}")
    print(f"done in {time.time() - t0:.0f} s")
    return 0


def cmd_sweep(a: argparse.Namespace) -> int:
    from .sweep import parse_grid, run_sweep
    from .worlds import WORLDS

    grid = parse_grid(a.grid)
    _threads(a.threads)
    if a.world and a.world not in WORLDS and not a.world.startswith("gym:"):
        raise UserError(f"unknown world {a.world!r} (valid: {', '.join(WORLDS)})")
    if a.device:
        _check_device(C.resolve(device=a.device))
    t0 = time.time()
    table = run_sweep(
        grid,
        Path(a.out),
        preset=C.DEFAULT_PRESET if a.preset is None else a.preset,
        overrides=a.overrides,
        jobs=_jobs(a),
        progress=not a.no_progress,
        backend=a.backend,
        address=a.address,
        tensorboard=_tensorboard(a),
        world=a.world,
        realizations=a.realizations,
        games=a.games,
        seed=a.seed,
        device=a.device,
        dtype=a.dtype,
    )
    print(table)
    print(f"sweep: done in {time.time() - t0:.0f} s; runs and summary.csv in {a.out}")
    return 0


def cmd_figure(a: argparse.Namespace) -> int:
    from .experiments import redraw

    if not Path(a.dir).is_dir():
        raise UserError(f"{a.dir}: no such directory")
    for p in redraw(a.panel, Path(a.dir)):
        print(p)
    return 0


def cmd_list(a: argparse.Namespace) -> int:
    from .panels import list_panels, panels_data

    if a.json:
        _print_json(panels_data())
        return 0
    print(list_panels())
    return 0


def cmd_bench(a: argparse.Namespace) -> int:
    from .bench import run_bench

    def ints(text: str, what: str) -> tuple[int, ...]:
        try:
            vals = tuple(int(x) for x in text.split(",") if x.strip())
        except ValueError:
            raise UserError(f"--{what}: expected integers like 1,10 (got {text!r})") from None
        if any(v < 1 for v in vals):
            raise UserError(f"--{what}: values must be >= 1")
        return vals

    if a.trend is not None:
        from .bench import format_trend

        report = format_trend(Path(a.trend), a.games * 2)
        print(report)
        if a.out:
            write_text(Path(a.out), report + "\n")
        return 0
    _check_device(C.resolve(device=a.device))
    report = run_bench(
        world=a.world,
        batches=ints(a.batches, "batches") or (1,),
        games=a.games,
        device=a.device,
        dtype=a.dtype,
        large=ints(a.large, "large"),
        oracle=not a.no_oracle,
        threads=a.threads,
    )
    if a.out:
        write_text(Path(a.out), report + "\n")
    return 0


def cmd_dream(a: argparse.Namespace) -> int:
    from .watch import watch_dream

    _threads(None)
    if not Path(a.run_dir).is_dir():
        raise UserError(f"{a.run_dir}: no such run directory")
    out = Path(a.out) if a.out else None
    for p in watch_dream(Path(a.run_dir), out, a.realization, a.frames, from_step=a.from_step):
        print(p)
    return 0


def cmd_export(a: argparse.Namespace) -> int:
    from .interop.nir_export import export_nir

    if a.format != "nir":
        raise UserError(f"unknown export format {a.format!r} (valid: nir)")
    _threads(None)
    for p in export_nir(Path(a.run_dir), a.realization, Path(a.out) if a.out else None):
        print(p)
    return 0


def cmd_stats(a: argparse.Namespace) -> int:
    from .interop.cost import write_report

    table, path = write_report(Path(a.run_dir), a.out)
    if a.json:
        print(path.read_text(), end="")
        return 0
    print(table)
    print(f"written: {path}")
    return 0


def cmd_diagnose(a: argparse.Namespace) -> int:
    from .diagnose import diagnose

    _threads(None)
    if not Path(a.run_dir).is_dir():
        raise UserError(f"{a.run_dir}: no such run directory")
    try:
        plans = tuple(int(x) for x in a.plans.split(",") if x.strip())
    except ValueError:
        raise UserError(f"--plans {a.plans!r}: expected integers, e.g. 1,4,8") from None
    if any(n < 1 for n in plans):
        raise UserError(f"--plans {a.plans!r}: every n_fut must be at least 1")
    out = Path(a.out) if a.out else None
    if a.counterfactual:
        from .counterfactual import counterfactual

        try:
            ks = tuple(int(x) for x in a.ks.split(",") if x.strip())
        except ValueError:
            raise UserError(f"--ks {a.ks!r}: expected integers, e.g. 1,5,10,20") from None
        games = a.games if a.games is not None else 10
        for p in counterfactual(
            Path(a.run_dir), out, games, ks, a.every, progress=not a.no_progress
        ):
            print(p)
        return 0
    games = a.games if a.games is not None else 100
    for p in diagnose(
        Path(a.run_dir), out, games, a.horizon, plans=plans, progress=not a.no_progress
    ):
        print(p)
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    from . import stats

    runs: dict[str, Path] = {}
    for item in a.runs:
        # labels and paths may both hold "=" (n_fut=4, sweep points): the first split whose
        # right-hand side is a directory, else the first "="
        cuts = [i for i, ch in enumerate(item) if ch == "="]
        at = next((i for i in cuts if Path(item[i + 1 :]).is_dir()), cuts[0] if cuts else -1)
        label, path = (item[:at], item[at + 1 :]) if at >= 0 else ("", "")
        if not label or not path:
            raise UserError(f"{item!r}: expected LABEL=RUN_DIR, e.g. dreaming=runs/fig2c/dreaming")
        if label in runs:
            raise UserError(f"label {label!r} given twice")
        if not Path(path).is_dir():
            raise UserError(f"{path}: no such run directory")
        runs[label] = Path(path)
    if a.against is not None and a.against not in runs:
        raise UserError(f"--against {a.against!r}: not one of the labels {sorted(runs)}")
    table = stats.summarize(runs)
    text = stats.format_table(table)
    contrast, rows = "", []
    if a.against is not None:  # before anything is printed: a bad --from-game is one line
        try:
            rows = stats.contrasts(runs, a.against, a.from_game)
        except stats.StatsError as err:
            raise UserError(f"--against: {err} (shorter runs: lower --from-game)") from None
        contrast = stats.format_contrasts(rows, a.from_game)
    if a.json:
        _print_json({"stats": table, "contrasts": rows})
    else:
        print(text)
        if contrast:
            print("\n" + contrast)
    if a.out:
        out = ensure_dir(Path(a.out))
        stats.write_stats(table, out / "stats.csv")
        write_text(out / "stats.txt", text + "\n")
        if contrast:
            write_text(out / "contrasts.txt", contrast + "\n")
    return 0


def cmd_encoder(a: argparse.Namespace) -> int:
    from .worlds.encoder_training import encoder_train_main

    _threads(None)
    _check_device(C.resolve(device=a.device))
    agent = None
    if a.agent_run is not None:
        from .watch import agent_frames
        from .worlds.encoder_training import TEST_SEED_OFFSET

        n_test = max(16, a.agent_frames // 10)
        agent = {
            "run": a.agent_run,
            "train": agent_frames(a.agent_run, a.agent_frames, a.seed),
            "test": agent_frames(a.agent_run, n_test, a.seed + TEST_SEED_OFFSET),
        }
    if a.out is None:
        from .worlds.atari import default_encoder_dir

        a.out = str(default_encoder_dir(a.arch))
    encoder_train_main(
        world=a.world,
        out=a.out,
        frames=a.frames,
        epochs=a.epochs,
        seed=a.seed,
        device=a.device,
        code_activation=a.code_activation,
        arch=a.arch,
        patience=a.patience,
        batch_size=a.batch_size,
        lr=a.lr,
        init=a.init,
        agent=agent,
        pool=a.pool,
    )
    from .worlds.atari import default_encoder_dir

    if Path(a.out).expanduser().resolve() == default_encoder_dir(a.arch).resolve():
        print(f"encoder saved in {a.out}  (where --world boxing-pixels looks for it)")
    else:
        print(f"encoder saved in {a.out}  (use: --set world_options.encoder={a.out})")
    return 0


COMMANDS = {
    "train": cmd_train,
    "params": cmd_params,
    "worlds": cmd_worlds,
    "presets": cmd_presets,
    "reproduce": cmd_reproduce,
    "sweep": cmd_sweep,
    "figure": cmd_figure,
    "list": cmd_list,
    "bench": cmd_bench,
    "dream": cmd_dream,
    "diagnose": cmd_diagnose,
    "compare": cmd_compare,
    "encoder": cmd_encoder,
    "export": cmd_export,
    "stats": cmd_stats,
}


_USER_ERRORS = (
    ("biodream.config", "ConfigError"),
    ("biodream.runs", "RunError"),
    ("biodream.safe_io", "RunError"),
    ("biodream.worlds.base", "WorldError"),
    ("biodream.training", "TrainingDiverged"),
    ("biodream.panels", "ExperimentError"),
    ("biodream.figures", "FigureError"),
    ("biodream.stats", "StatsError"),
    ("biodream.parallel", "TaskError"),
    ("biodream.interop", "InteropError"),
)
"""Errors that end in one line and exit code 2, as (module, class). They are looked up
only in modules already imported (one not imported cannot have raised), so that every
command does not pay for importing matplotlib and scipy just to catch their errors."""


def _is_user_error(err: BaseException) -> bool:
    if isinstance(err, UserError):
        return True
    for module, name in _USER_ERRORS:
        mod = sys.modules.get(module)
        if mod is not None and isinstance(err, getattr(mod, name)):
            return True
    return False


_PATH_ERRNOS = (errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.ENOENT)
"""OSErrors that a path the user gave causes (exit code 2); the others (read-only, disk
full, file too large, I/O error) are the environment's (exit code 1)."""


def _os_error(err: OSError) -> str:
    where = " -> ".join(str(f) for f in (err.filename, err.filename2) if f is not None)
    what = err.strerror or (str(err).splitlines() or [type(err).__name__])[0]
    return f"{where}: {what}" if where else what


def _check_paths(a: argparse.Namespace) -> None:
    """Paths given on the command line: none empty (an empty one would mean the current
    folder), and an output folder that is a file refused before anything is done."""
    for name in ("out", "run_dir", "dir", "resume", "tensorboard", "trend"):
        if getattr(a, name, None) == "":
            raise UserError(f"--{name.replace('_', '-')}: an empty path")
    folder_out = a.command in ("reproduce", "sweep", "dream", "diagnose", "export", "compare")
    if folder_out and a.out and os.path.lexists(a.out) and not Path(a.out).is_dir():
        raise UserError(f"--out {a.out}: a file, not a folder")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    try:
        args = build_parser().parse_args(argv)
        _check_paths(args)
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        _ignore_interrupts()  # a further Ctrl-C must not break the exit (atexit hooks)
        print(
            "biodream: interrupted; the last checkpoint is kept (continue with --resume)",
            file=sys.stderr,
        )
        return 130
    except OSError as err:
        print(f"biodream: error: {_os_error(err)}", file=sys.stderr)
        return 2 if err.errno in _PATH_ERRNOS else 1
    except Exception as err:
        if not _is_user_error(err):
            raise
        text = str(err).strip()
        line = text.splitlines()[0] if text else type(err).__name__
        print(f"biodream: error: {line}", file=sys.stderr)
        return 2


def _ignore_interrupts() -> None:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass


if __name__ == "__main__":
    sys.exit(main())

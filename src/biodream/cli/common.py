"""What the commands share: the one-line error, the parser and help format, the converters
of option values, the options that set config keys (``CONFIG_FLAGS``) and the option
groups of the commands that build a Config, train many runs or print JSON.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pydantic.fields import FieldInfo

from biodream.core import config as C


class UserError(Exception):
    """An error to show as one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        """One line, printed by :func:`biodream.cli.main` after "biodream: error: ": the
        command's name (``train: ...``) where a command's parser refuses, nothing more at
        the top (no "biodream: error: biodream: ..."); no command at all names them."""
        command = self.prog.partition(" ")[2]
        if not command and "required: COMMAND" in message:
            names = ", ".join(self._subparsers_names())
            message = f"no command given; one of: {names} (biodream COMMAND --help)"
        raise UserError(f"{command}: {message}" if command else message)

    def _subparsers_names(self) -> list[str]:
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return list(action.choices)
        return []


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: X)" only where the help does not already say what the default is
    and there is one to show (not None, not a flag's False)."""

    def _get_help_string(self, action):
        text = action.help or ""
        nothing = action.default is None or action.default is False or action.default == []
        if "default" in text or nothing or action.default == argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)

    def _fill_text(self, text, width, indent):
        """An epilog of examples (its first line ``examples:``) keeps its lines."""
        if text.startswith("examples:"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def formatter(prog):
    return _HelpFormatter(prog, max_help_position=32, width=100)


def name_list(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def records(text: str) -> list[int]:
    try:
        games = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected games like 0,25 (got {text!r})") from None
    if any(g < 0 for g in games):
        raise argparse.ArgumentTypeError("record games must be >= 0")
    return games


def _number(text: str, convert: Callable[[str], Any], what: str) -> Any:
    """``convert(text)``, or the one-line argparse error "expected <what> (got 'text')"."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what} (got {text!r})") from None


def nonneg(text: str) -> int:
    v = _number(text, int, "an integer")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {v})")
    return v


def positive(text: str) -> int:
    v = _number(text, int, "an integer")
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {v})")
    return v


def positive_float(text: str) -> float:
    v = _number(text, float, "a number")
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
    ConfigFlag("--realizations", ("realizations",), positive, short="-B"),
    ConfigFlag("--games", ("games",), nonneg),
    ConfigFlag("--dreams", ("phases.n_dreams",), nonneg),
    ConfigFlag("--plan", ("phases.n_fut",), nonneg, metavar="N_FUT"),
    ConfigFlag("--dream-init", ("phases.dream_init",)),
    ConfigFlag("--start-learn", ("agent.start_learn",), nonneg),
    ConfigFlag("--no-awake-learning", ("agent.learn_awake",), value=False),
    ConfigFlag("--no-dream-learning", ("agent.learn_dream",), value=False),
    ConfigFlag("--freeze-model-after", ("model.freeze_after",), nonneg, metavar="K"),
    ConfigFlag("--stochastic", ("agent.stochastic", "model.stochastic"), value=True),
    ConfigFlag("--online-agent", ("agent_fast",), value=False),
    ConfigFlag("--record", ("record",), records, metavar="G1,G2"),
    ConfigFlag("--checkpoint-every", ("checkpoint_every",), positive),
    ConfigFlag("--seed", ("seed",), nonneg),
    ConfigFlag("--dtype", ("dtype",)),
)
"""Every flag that is a config key, in the order `train --help` lists them (--seed and
--dtype with the options every config-building command shares)."""


_FLAGS = {f.flag: f for f in CONFIG_FLAGS}


SHARED_FLAGS = ("--seed", "--dtype")


def field_info(key: str) -> FieldInfo:
    """The pydantic field of a dotted config key (``model.lr_W``)."""
    model: Any = C.Config
    *parents, name = key.split(".")
    for part in parents:
        model = model.model_fields[part].annotation
    return model.model_fields[name]


def config_value(cfg: Any, key: str) -> Any:
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


@functools.cache
def preset_configs() -> dict[str, C.Config]:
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
        n: "/".join(dict.fromkeys(_show(config_value(c, k)) for k in keys))
        for n, c in preset_configs().items()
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


def add_config_flags(p, *flags: str) -> None:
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


def flag_updates(a: argparse.Namespace, *flags: str) -> dict[str, Any]:
    """What the CONFIG_FLAGS given (those named in ``flags``, all when none are) set, as
    typed values in nested dicts (``--dreams 1``: ``{"phases": {"n_dreams": 1}}``) for
    ``config.resolve(updates=)``; reproduce names only SHARED_FLAGS (its --games and -B are
    the panel's, not these)."""
    out: dict[str, Any] = {}
    for f in [_FLAGS[name] for name in flags] if flags else CONFIG_FLAGS:
        given = getattr(a, f.dest, None)
        if given is None or given is False:
            continue
        for key in f.keys:
            *parents, name = key.split(".")
            node = out
            for part in parents:
                node = node.setdefault(part, {})
            node[name] = given if f.value is None else f.value
    return out


def add_tensorboard_option(p) -> None:
    p.add_argument(
        "--tensorboard",
        metavar="DIR",
        default=None,
        help="also log each game's metrics as TensorBoard scalars, as SB3 and CleanRL name "
        "them (charts/episodic_return, ...; step = interactions), one folder per run in DIR "
        "(pip install tensorboard)",
    )


def tensorboard_dir(a: argparse.Namespace) -> Path | None:
    """``--tensorboard DIR``, once DIR is known to be a folder or absent and the package to
    be there (one-line errors); train, reproduce and sweep all check it here."""
    if not getattr(a, "tensorboard", None):
        return None
    if os.path.lexists(a.tensorboard) and not Path(a.tensorboard).is_dir():
        raise UserError(f"--tensorboard {a.tensorboard}: not a folder")
    from biodream.interop import need

    need("torch.utils.tensorboard", "tensorboard", "tensorboard")
    return Path(a.tensorboard)


def add_condition_options(p: argparse.ArgumentParser, *, world: bool = True) -> None:
    """Options shared by commands that build a Config."""
    add_what_options(p, world=world)
    add_performance_options(p)


def add_what_options(p, *, world: bool = True) -> None:
    """What a config is made of: ``--world``, ``--preset``, ``--set``, ``--seed`` (``p`` a
    parser or an argument group)."""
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


def add_performance_options(p) -> None:
    """Where and how fast: ``--device``, ``--dtype``, ``--threads``."""
    p.add_argument("--device", default=None, help="torch device: cpu, cuda, cuda:1")
    add_config_flags(p, "--dtype")
    p.add_argument(
        "--threads", type=positive, default=None, help="torch CPU threads (default: 1 per process)"
    )


def add_run_options(p: argparse.ArgumentParser, progress: str, *, world: bool = True) -> None:
    """What every training command's options end with: ``--no-progress`` (its help
    ``progress``), ``--tensorboard`` and the condition options."""
    p.add_argument("--no-progress", action="store_true", help=progress)
    add_tensorboard_option(p)
    add_condition_options(p, world=world)


def check_device_option(a: argparse.Namespace) -> None:
    """``--device``, where given, is one this machine has (one-line error)."""
    if a.device:
        check_device(C.resolve(device=a.device))


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """Where the trainings of a command that runs many run (see biodream.experiments.parallel)."""
    p.add_argument(
        "--jobs",
        "-j",
        type=positive,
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


def command(sub, name: str, help: str, description: str | None = None):
    return sub.add_parser(name, help=help, description=description, formatter_class=formatter)


def add_json_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json", action="store_true", help="print the table as JSON (for scripts and notebooks)"
    )


def jsonable(x: Any) -> Any:
    """Plain JSON data: dataclasses and dicts walked, numpy arrays as lists, NaN as null."""
    import dataclasses
    import math

    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    if isinstance(x, dict):
        return {" vs ".join(k) if isinstance(k, tuple) else str(k): jsonable(v)
                for k, v in x.items()}  # fmt: skip
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return jsonable(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def print_json(data: Any) -> None:
    print(json.dumps(jsonable(data), indent=1))


def make_config(a: argparse.Namespace) -> C.Config:
    return C.resolve(
        C.DEFAULT_PRESET if a.preset is None else a.preset,
        list(a.overrides),
        flag_updates(a),
        **condition_fields(a),
    )


def condition_fields(a: argparse.Namespace) -> dict:
    """The config keys of the shared options that are not CONFIG_FLAGS."""
    return {k: getattr(a, k) for k in ("world", "device")}


def check_device(cfg: C.Config) -> None:
    if cfg.device == "cpu":
        return  # no torch import: a command refused later says so in a blink
    import torch

    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {cfg.device!r} asked for but CUDA is not available here")
    if cfg.device.startswith("mps") and not torch.backends.mps.is_available():
        raise UserError(f"device {cfg.device!r} asked for but MPS is not available here")


def set_threads(n: int | None) -> None:
    import torch

    torch.set_num_threads(n or 1)


def n_jobs(a: argparse.Namespace) -> int:
    if a.address and a.backend != "ray":
        raise UserError("--address needs --backend ray")
    if a.jobs:
        return a.jobs
    if a.backend == "ray":
        from biodream.experiments.parallel import ray_cpus

        return ray_cpus(a.address)
    return os.cpu_count() or 1

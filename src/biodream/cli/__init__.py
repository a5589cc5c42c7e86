"""The ``biodream`` command line: a thin layer over the library.

Every user error (unknown world, bad value, broken file) ends in one line on stderr and
exit code 2; nothing already written is changed.

One module per command, its parser beside its handler (``add_parser(sub)``, ``run(args)``);
what they share is in :mod:`biodream.cli.common`. This module builds the parser and runs a
command, turning its errors into one line.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

from biodream.cli import (
    bench,
    compare,
    diagnose,
    dream,
    encoder,
    export,
    figure,
    listing,
    params,
    presets,
    reproduce,
    stats,
    sweep,
    train,
    worlds,
)
from biodream.cli.common import (
    CONFIG_FLAGS,
    ConfigFlag,
    Parser,
    UserError,
    add_config_flags,
    field_info,
    flag_updates,
    formatter,
    make_config,
)

__all__ = [
    "CONFIG_FLAGS",
    "COMMANDS",
    "ConfigFlag",
    "UserError",
    "add_config_flags",
    "build_parser",
    "field_info",
    "flag_updates",
    "main",
    "make_config",
]

_COMMANDS = (
    ("train", train),
    ("reproduce", reproduce),
    ("sweep", sweep),
    ("figure", figure),
    ("list", listing),
    ("bench", bench),
    ("dream", dream),
    ("diagnose", diagnose),
    ("compare", compare),
    ("encoder", encoder),
    ("params", params),
    ("worlds", worlds),
    ("presets", presets),
    ("export", export),
    ("stats", stats),
)
"""Each command and its module, in the order `biodream --help` lists them."""

COMMANDS = {name: module.run for name, module in _COMMANDS}


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="biodream",
        formatter_class=formatter,
        description=(
            "Dreaming and planning in recurrent spiking networks (Capone & Paolucci): "
            "an agent and a world model of LIF neurons learning online with local rules."
        ),
    )
    from biodream import __version__

    p.add_argument("--version", action="version", version=f"biodream {__version__}")
    p.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="FILE",
        help="a .py file (or module name) of your own that registers variants "
        "(biodream.register_variant); imported before the command runs, and by its workers "
        "(repeat for several)",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for _, module in _COMMANDS:
        module.add_parser(sub)
    return p


_USER_ERRORS = (
    ("biodream.core.config", "ConfigError"),
    ("biodream.run.directory", "RunError"),
    ("biodream.run.safe_io", "RunError"),
    ("biodream.worlds.base", "WorldError"),
    ("biodream.run.training", "TrainingDiverged"),
    ("biodream.experiments.panels", "ExperimentError"),
    ("biodream.experiments.figures", "FigureError"),
    ("biodream.experiments.curve_stats", "StatsError"),
    ("biodream.experiments.parallel", "TaskError"),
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


def _load_plugins(plugins: list[str]) -> None:
    """``--plugin``: imported here, and named in the environment that workers inherit."""
    if not plugins:
        return
    from biodream.variants import PLUGINS_ENV, load_plugins

    names = [str(Path(p).resolve()) if p.endswith(".py") else p for p in plugins]
    inherited = [s for s in os.environ.get(PLUGINS_ENV, "").split(os.pathsep) if s]
    load_plugins(os.pathsep.join(names))
    os.environ[PLUGINS_ENV] = os.pathsep.join(dict.fromkeys(inherited + names))


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    try:
        args = build_parser().parse_args(argv)
        _check_paths(args)
        _load_plugins(args.plugin)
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

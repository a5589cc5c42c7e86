"""What the tests of the command line share: ``biodream`` run as a user runs it (a
subprocess) and the check that an error is one line.

Import them as ``from conftest import biodream, one_line`` (pytest puts ``tests/`` on the
path). ``biodream_here`` runs the same command line in the test's process (no interpreter start
and torch import, about 2-4 s each): for the refusals and short runs whose subject is what
biodream does, not how a process starts, stops or is signalled; every command keeps its
smoke test and an error test run as a user would (``biodream``).
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

_SCRIPT = Path(sys.executable).with_name("biodream")
BIODREAM = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "biodream.cli"]
"""The ``biodream`` console script beside this Python, else ``python -m biodream.cli``."""
ENV = dict(os.environ, PYTHONWARNINGS="ignore")

NOISE = ("A.L.E", "Stella")
"""Lines of the emulator's banner, not biodream's."""


def biodream(*args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """``biodream ARGS`` in a subprocess (each argument as ``str``), its output captured;
    ``kw`` (``cwd``, ``env``, ``preexec_fn``, ...) goes to ``subprocess.run``."""
    kw.setdefault("env", ENV)
    return subprocess.run(
        [*BIODREAM, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw
    )


def biodream_here(*args) -> subprocess.CompletedProcess:
    """``biodream ARGS`` run by ``biodream.cli.main`` in this process, its exit code (an
    argparse refusal's too) and what it printed on ``sys.stdout``/``sys.stderr`` returned as
    :func:`biodream` returns them. An exception that is not a user error propagates (a
    traceback a user would have seen fails the test)."""
    from biodream import cli

    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = cli.main([str(a) for a in args])
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else 0 if stop.code is None else 1
    return subprocess.CompletedProcess(["biodream", *map(str, args)], code, out.getvalue(),
                                       err.getvalue())  # fmt: skip


def start(*args) -> subprocess.Popen:
    """``biodream ARGS`` started in the background (stdout dropped, stderr piped)."""
    return subprocess.Popen(
        [*BIODREAM, *map(str, args)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


def one_line(p: subprocess.CompletedProcess, code: int = 2) -> str:
    """The one line a failed command printed on stderr: exit code ``code``, no traceback,
    nothing else but the emulator's banner and ``biodream: note`` lines (advice, not
    errors)."""
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not any(n in ln for n in NOISE)]
    lines = [ln for ln in lines if not ln.startswith("biodream: note")]
    assert p.returncode == code and len(lines) == 1, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    return lines[0]

"""Registers the ``fair-confirm`` panel (PROTOCOL.md beside this file) from the fair
screening's choice, for the command line that runs it::

    biodream --plugin docs/results/fair-confirm/panel.py reproduce fair-confirm \\
        --preset authors --parts K -j 2 --order listed \\
        --out RUNS/fair-confirm --recorded docs/results/fair-confirm

The conditions are report.py's :func:`confirmation_panel` of
``docs/results/fair-screening/choose.txt``: the panel and its report read the same choice,
written once. Until the screening has chosen, the plugin fails in one line (report.py's
"no verdict" reason), and nothing runs.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import biodream

HERE = Path(__file__).resolve().parent
CHOICE = HERE.parent / "fair-screening" / "choose.txt"


def _report():
    """report.py beside this file, imported by path (a study folder is not a package)."""
    name = "biodream_fair_confirm_report"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, HERE / "report.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


report = _report()
PANEL = biodream.register_panel(report.confirmation_panel(report.read_choice(CHOICE)))

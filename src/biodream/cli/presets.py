"""``biodream presets``: what each preset follows and what it leaves out."""

from __future__ import annotations

import argparse
import textwrap

from biodream.cli.common import command
from biodream.core import config as C


def add_parser(sub) -> None:
    command(sub, "presets", "list the presets: what each follows and what it leaves out")


def run(a: argparse.Namespace) -> int:
    for name, text in C.PRESET_NOTES.items():
        default = " (default)" if name == C.DEFAULT_PRESET else ""
        print(f"{name}{default}\n" + textwrap.fill(text, 96, initial_indent="  ",
                                                     subsequent_indent="  "))  # fmt: skip
    return 0

"""``biodream worlds``: the worlds."""

from __future__ import annotations

import argparse

from biodream.cli.common import command


def add_parser(sub) -> None:
    command(sub, "worlds", "list the worlds")


def run(a: argparse.Namespace) -> int:
    from biodream.worlds import WORLDS

    for name, desc in WORLDS.items():
        print(f"{name:16s} {desc}")
    return 0

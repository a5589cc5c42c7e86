"""``biodream list``: the paper's panels and what each reproduces."""

from __future__ import annotations

import argparse

from biodream.cli.common import add_json_option, command, print_json


def add_parser(sub) -> None:
    lp = command(sub, "list", "the paper's panels and what each reproduces")
    add_json_option(lp)


def run(a: argparse.Namespace) -> int:
    from biodream.experiments.registry import list_panels, panels_data

    if a.json:
        print_json(panels_data())
        return 0
    print(list_panels())
    return 0

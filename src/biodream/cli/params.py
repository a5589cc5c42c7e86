"""``biodream params``: every parameter with its preset values."""

from __future__ import annotations

import argparse

from biodream.cli.common import command, config_value, field_info, preset_configs
from biodream.core import config as C


def add_parser(sub) -> None:
    command(sub, "params", "list every parameter with its preset values")


def run(a: argparse.Namespace) -> int:
    rows = []
    cfgs = preset_configs()
    for key in C.known_keys():
        vals = [str(config_value(cfgs[n], key)) for n in C.PRESETS]
        rows.append((key, *vals, field_info(key).description or ""))
    head = ("parameter", *C.PRESETS, "meaning")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head) - 1)]
    for r in [head, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(r[:-1], widths, strict=False)) + "  " + r[-1])
    return 0

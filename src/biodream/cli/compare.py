"""``biodream compare``: the statistics of any conditions side by side."""

from __future__ import annotations

import argparse
from pathlib import Path

from biodream.cli.common import UserError, add_json_option, command, nonneg, print_json
from biodream.run.safe_io import ensure_dir, write_text


def add_parser(sub) -> None:
    cp = command(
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
    cp.add_argument("--from-game", type=nonneg, default=50, help="first game of the contrasts' AUC")
    add_json_option(cp)


def run(a: argparse.Namespace) -> int:
    from biodream.experiments import curve_stats as stats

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
        print_json({"stats": table, "contrasts": rows})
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

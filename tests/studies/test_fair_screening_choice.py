"""docs/results/fair-screening/choose.py on synthetic cells: cells run whole or in parts,
the best of each family, the edge rule, the power rule's n."""

from __future__ import annotations

import numpy as np
from synthetic import RESULTS, load_script, write_metrics

from biodream.experiments.panels import condition_dirs
from biodream.experiments.studies import fair_screening

SCRIPT = RESULTS / "fair-screening" / "choose.py"
R, G = 10, 1000


def lift(label: str, peak: dict[str, float]) -> float:
    """A family's AUC as a bump in log2 lr around its peak (no replays: 0.5 more)."""
    fam = label.split(":")[0]
    f = float(label.split(" x")[1].split(",")[0])
    bonus = 0.5 if "0 replays" in label else 0.0
    return -0.3 * (np.log2(f) - np.log2(peak[fam])) ** 2 + bonus


def write_cells(root, peak, parts=("no model: lr x4, 0 replays",), skip_done=()):
    rng = np.random.default_rng(1)
    for label, d in condition_dirs(fair_screening(), root).items():
        level = -1.0 + lift(label, peak) + 0.1 * rng.standard_normal((R, 1))
        rewards = level + 0.3 * rng.standard_normal((R, G))
        pieces = [(d / "part0", 0, 5), (d / "part5", 5, 10)] if label in parts else [(d, 0, R)]
        for run, lo, hi in pieces:
            write_metrics(run / "metrics.csv", rewards[lo:hi], offset=lo)
            if label not in skip_done or run.name != "part5":
                (run / "DONE").write_text("")


def test_the_choice_with_a_cell_in_parts(tmp_path, capsys):
    choose = load_script(SCRIPT)
    peak = {"no model": 4.0, "learned dreams": 2.0, "ceiling": 1.0}
    write_cells(tmp_path, peak)
    assert choose.main(tmp_path) == 0
    out = capsys.readouterr().out
    assert "   no model: no model: lr x4, 0 replays:" in out
    assert "   learned dreams: learned dreams: lr x2:" in out
    assert "   ceiling: ceiling: lr x1:" in out
    n = int(out.split("chosen n = ")[1].split()[0])
    assert n >= 60 and n % 5 == 0


def test_a_part_without_done_is_not_finished(tmp_path, capsys):
    choose = load_script(SCRIPT)
    cell = "no model: lr x4, 0 replays"
    write_cells(tmp_path, {"no model": 4.0, "learned dreams": 2.0, "ceiling": 1.0},
                skip_done=(cell,))  # fmt: skip
    assert choose.main(tmp_path) == 1
    assert f"1 of 25 cells not finished: {cell}" in capsys.readouterr().out


def test_a_best_cell_on_the_edge_asks_for_the_next_factor(tmp_path, capsys):
    choose = load_script(SCRIPT)
    write_cells(tmp_path, {"no model": 64.0, "learned dreams": 2.0, "ceiling": 1.0})
    assert choose.main(tmp_path) == 2
    out = capsys.readouterr().out
    assert "the edge rule adds: no model: lr x32" in out and "no choice yet" in out

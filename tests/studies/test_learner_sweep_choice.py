"""Issue 25's choice of control (c) from the learner sweep
(docs/results/learner-sweep/choose_c.py): nothing is chosen from an unfinished sweep, the
largest mean AUC from game 50 wins, and a tie to 3 decimals goes to fewer replay updates,
then to the lower learning rate (docs/results/ceiling-confirm/PROTOCOL.md, "Selection")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from synthetic import RESULTS, load_script, write_done

from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.registry import get_panel

SCRIPT = RESULTS / "learner-sweep" / "choose_c.py"


def _script():
    return load_script(SCRIPT)


def _write(root: Path, lift: dict[str, float], skip: str = "") -> None:
    p = get_panel("learner-sweep")
    for label, d in condition_dirs(p, root).items():
        if label != skip:
            rewards = np.full((10, 1000), -1.0 + lift.get(label, 0.0))
            write_done(d, condition_config(p, label), rewards)


def _chosen(root: Path, capsys) -> str:
    assert _script().main(root) == 0
    out = capsys.readouterr().out
    return out.split("(c), the best tuned learner without a model: ")[1].split(" (")[0]


def test_nothing_is_chosen_from_an_unfinished_sweep(tmp_path, capsys):
    _write(tmp_path, {"lr x2, 3 replays": 0.5}, skip="lr x4, 10 replays")
    assert _script().main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "lr x4, 10 replays" in out and "(c)" not in out


def test_the_largest_mean_auc_is_chosen(tmp_path, capsys):
    _write(tmp_path, {"lr x2, 3 replays": 0.5, "lr x4, 1 replays": 0.4})
    assert _chosen(tmp_path, capsys) == "lr x2, 3 replays"


def test_ties_go_to_fewer_replays_then_the_lower_rate(tmp_path, capsys):
    # equal to 3 decimals (0.5001 vs 0.5004): the one with fewer replay updates
    _write(tmp_path, {"lr x0.5, 10 replays": 0.5004, "lr x4, 1 replays": 0.5001})
    assert _chosen(tmp_path, capsys) == "lr x4, 1 replays"
    # same replays: the lower learning rate
    _write(tmp_path, {"lr x0.5, 10 replays": 0.0, "lr x4, 3 replays": 0.5, "lr x2, 3 replays": 0.5})
    assert _chosen(tmp_path, capsys) == "lr x2, 3 replays"


def test_the_sweep_best_at_lr_x1_and_10_replays_is_b(tmp_path, capsys):
    _write(tmp_path, {"lr x1, 10 replays": 0.5})
    assert _script().main(tmp_path) == 0
    assert "it is (b), 10 equal updates" in capsys.readouterr().out

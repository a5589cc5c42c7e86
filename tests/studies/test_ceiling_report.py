"""Issue 25's confirmation report (docs/results/ceiling-confirm/report.py), written before
any of its runs: no verdict while the panel is not chosen or its runs are unfinished or
foreign, and the pre-registered rule (shift >= 0.2 and Holm p < 0.05 against both (b) and
(c)) on synthetic runs where the answer is known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from synthetic import RESULTS, load_script, write_done

from biodream.experiments import registry as panels
from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.scheduling import condition_tasks

SCRIPT = RESULTS / "ceiling-confirm" / "report.py"
CEILING = "ceiling: emulator dynamics, true reward"


def _report():
    return load_script(SCRIPT)


def _panel(learner="lr x2, 1 replays"):
    return panels.ceiling_confirmation(
        (CEILING, panels.PANELS["ceiling-screening"].conditions[CEILING]),
        (learner, panels.PANELS["learner-sweep"].conditions[learner]),
    )


def _write(root: Path, p, lift: dict[str, float], games: int = 2000) -> None:
    rng = np.random.default_rng(0)
    for label, d in condition_dirs(p, root).items():
        rewards = -1.0 + lift.get(label, 0.0) + 0.05 * rng.standard_normal((30, games))
        write_done(d, condition_config(p, label), rewards)


def test_the_panel_is_the_protocol():
    p = _panel()
    cfgs = {label: condition_config(p, label) for label in p.conditions}
    assert p.realizations == 30 and p.games == 2000 and not p.paper
    assert all(c.realization_offset == 200 and c.games == 2000 for c in cfgs.values())
    ref, b, c, ceiling = cfgs.values()
    assert ref.phases.dream_branch == 10 and ref.phases.branch_dynamics == "model"
    assert b.phases.replay_updates == 10 and b.phases.dream_branch == 0
    assert b.model.freeze_after == 0 == c.model.freeze_after  # no model use: model frozen
    assert ref.model.freeze_after is None is ceiling.model.freeze_after
    assert c.phases.replay_updates == 1 and c.agent.lr_W == 2 * b.agent.lr_W
    assert ceiling.phases.branch_dynamics == "emulator" == ceiling.phases.branch_reward
    labels = list(p.conditions)
    assert p.extra["control"] == [(CEILING, labels[1]), (CEILING, labels[2])]
    # (c) = (b): run once, one primary pair
    same = _panel("lr x1, 10 replays")
    assert len(same.conditions) == 3 and same.extra["control"] == [(CEILING, labels[1])]


def test_the_registered_panel_is_the_screening_choice(tmp_path, capsys, monkeypatch):
    # PROTOCOL.md "Chosen": the emulator's dynamics and true reward; (c) = lr x4, 1 replays
    registered = panels.get_panel("ceiling-confirm")
    assert registered == _panel("lr x4, 1 replays")
    labels = list(registered.conditions)
    assert labels[2] == "(c) best learner: lr x4, 1 replays" and labels[3] == CEILING
    c = condition_config(registered, labels[2])
    assert c.agent.lr_W == 0.004 == c.agent.lr_R_pi and c.phases.replay_updates == 1
    # registered, with no run yet: no verdict
    assert _report().main(tmp_path) == 1
    assert "no verdict yet" in capsys.readouterr().out
    monkeypatch.delitem(panels.PANELS, "ceiling-confirm")  # before the screening had chosen
    assert _report().main(tmp_path) == 1
    assert "not registered yet" in capsys.readouterr().out


def test_no_verdict_from_unfinished_or_foreign_runs(tmp_path, capsys):
    p = _panel()
    _write(tmp_path, p, {}, games=100)
    assert _report().main(tmp_path, p) == 1
    assert "no verdict yet" in capsys.readouterr().out
    _write(tmp_path, p, {})
    label, d = next(iter(condition_dirs(p, tmp_path).items()))
    screened = condition_config(p, label).model_copy(update={"realization_offset": 0})
    write_done(d, screened, np.full((30, 2000), -1.0))
    assert _report().main(tmp_path, p) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "realization_offset" in out


def test_the_verdict_follows_the_pre_registered_rule(tmp_path, capsys):
    p = _panel()
    b, c = list(p.conditions)[1:3]
    _write(tmp_path / "pays", p, {CEILING: 0.5, b: 0.1, c: 0.2})
    assert _report().main(tmp_path / "pays", p) == 0
    out = capsys.readouterr().out
    assert f"{CEILING}: PAYS" in out and "HL shifts are >= 0.2 too" in out
    assert "Holm over 2 contrasts" in out and "sim steps/game" in out
    # 0.5 above (b) but only 0.1 above (c): it does not pay
    _write(tmp_path / "not", p, {CEILING: 0.5, c: 0.4})
    assert _report().main(tmp_path / "not", p) == 0
    assert f"{CEILING}: does not pay" in capsys.readouterr().out
    # no better than (b) and (c): it does not pay
    _write(tmp_path / "flat", p, {})
    assert _report().main(tmp_path / "flat", p) == 0
    assert f"{CEILING}: does not pay" in capsys.readouterr().out


def test_the_verdict_reads_the_confirmation_in_its_six_parts(tmp_path, capsys):
    """As it runs (`reproduce ceiling-confirm --parts 6`): each condition in part200 ...
    part225 of 5 realizations; no verdict while one part is missing, the verdict once all
    are in, the same as from one run per condition."""
    p = panels.get_panel("ceiling-confirm")
    rng = np.random.default_rng(1)
    lift = {CEILING: 0.5}
    pieces = []
    for label, d in condition_dirs(p, tmp_path).items():
        for piece, part in condition_tasks(condition_config(p, label), d, n_parts=6):
            rewards = -1.0 + lift.get(label, 0.0) + 0.05 * rng.standard_normal((5, 2000))
            pieces.append((part, piece, rewards))
    assert sorted({part.name for part, _, _ in pieces}) == [f"part{200 + 5 * k}" for k in range(6)]
    for part, piece, rewards in pieces[:-1]:
        write_done(part, piece, rewards)
    assert _report().main(tmp_path) == 1
    assert "no verdict yet" in capsys.readouterr().out
    write_done(*pieces[-1])
    assert _report().main(tmp_path) == 0
    assert f"{CEILING}: PAYS" in capsys.readouterr().out
    # a part of realizations outside 200-229 (the screening's 0-4) is foreign, not unfinished
    part, piece, rewards = pieces[0]
    write_done(part.parent / "part0", piece.model_copy(update={"realization_offset": 0}), rewards)
    assert _report().main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "parts cover" in out

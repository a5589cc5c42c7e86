"""Issue 26 §2's confirmation and screening reports (docs/results/dynapse-confirm/), written
before any of their runs: the panel is the protocol, no verdict while the panel is not
registered or its runs are unfinished or foreign, the pre-registered rule (shift >= 0.2 and
Holm p < 0.05 against the equal update and against no dreaming) on synthetic runs where the
answer is known, and the screening's lr rule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from synthetic import RESULTS, load_script, write_done

from biodream.experiments import registry as panels
from biodream.experiments.panels import condition_config, condition_dirs

HERE = RESULTS / "dynapse-confirm"
EQUAL, NONE = "no dreaming, 1 equal update", "no dreaming"


def _load(name: str):
    return load_script(HERE / f"{name}.py")


def _write(root: Path, p, lift: dict[str, float], games: int = 2000, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    for label, d in condition_dirs(p, root).items():
        R = p.realizations
        rewards = -1.0 + lift.get(label, 0.0) + 0.05 * rng.standard_normal((R, games))
        write_done(d, condition_config(p, label), rewards)


def test_the_panel_is_the_protocol():
    for lr, value in (("0.004", 0.004), ("0.002", 0.002)):
        p = panels.dynapse_confirmation(lr)
        cfgs = {label: condition_config(p, label) for label in p.conditions}
        assert p.realizations == 30 and p.games == 2000 and not p.paper
        for c in cfgs.values():
            assert c.preset == "dynapse" and c.realization_offset == 300 and c.games == 2000
            assert c.agent.lr_R_pi == value
        assert cfgs["dreaming"].phases.n_dreams == 1
        assert cfgs[EQUAL].phases.n_dreams == 0 and cfgs[EQUAL].phases.replay_updates == 1
        assert cfgs[NONE].phases.n_dreams == 0 and cfgs[NONE].phases.replay_updates == 0
        assert p.extra["control"] == [("dreaming", EQUAL), ("dreaming", NONE)]
    with pytest.raises(ValueError, match="valid: 0.004, 0.002"):
        panels.dynapse_confirmation("0.01")
    # registered after the screening, at the lr its rule picked (screening.txt)
    assert panels.PANELS["dynapse-confirm"] == panels.dynapse_confirmation(panels.DYNAPSE_LR)
    assert panels.DYNAPSE_LR == "0.002"


def test_no_verdict_before_registration_or_from_unfinished_or_foreign_runs(
    tmp_path, capsys, monkeypatch
):
    report = _load("report")
    assert report.main(tmp_path) == 1
    assert "no verdict yet" in capsys.readouterr().out  # registered, no runs
    monkeypatch.delitem(panels.PANELS, "dynapse-confirm")
    assert report.main(tmp_path) == 1
    assert "not registered yet" in capsys.readouterr().out
    p = panels.dynapse_confirmation("0.004")
    _write(tmp_path, p, {}, games=100)
    assert report.main(tmp_path, p) == 1
    assert "no verdict yet" in capsys.readouterr().out
    _write(tmp_path, p, {})
    d = condition_dirs(p, tmp_path)["dreaming"]
    other_lr = condition_config(panels.dynapse_confirmation("0.002"), "dreaming")
    write_done(d, other_lr, np.full((30, 2000), -1.0))
    assert report.main(tmp_path, p) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "lr_R_pi" in out


def test_the_verdict_follows_the_pre_registered_rule(tmp_path, capsys):
    report, p = _load("report"), panels.dynapse_confirmation("0.004")
    _write(tmp_path / "pays", p, {"dreaming": 0.6, EQUAL: 0.2})
    assert report.main(tmp_path / "pays", p) == 0
    out = capsys.readouterr().out
    assert "dreaming: PAYS" in out and "Holm over 2 contrasts" in out
    assert f"against {EQUAL}: pays" in out and "(follow-up -0.145)" in out
    # the follow-up replicated against no dreaming, but an equal update does as well
    _write(tmp_path / "equal", p, {"dreaming": 0.6, EQUAL: 0.55})
    assert report.main(tmp_path / "equal", p) == 0
    out = capsys.readouterr().out
    assert "dreaming: does not pay" in out
    assert f"against {NONE}: pays" in out and f"against {EQUAL}: does not pay" in out


def test_the_screening_report_and_its_lr_rule(tmp_path, capsys):
    screening, p = _load("screening"), panels.get_panel("dynapse")
    assert p.realizations == 10 and p.games == 2000
    # dreaming at lr 0.004 lands on the follow-up's -0.145, at 0.002 far from it
    lifts = {"dreaming": 0.855, "dreaming, lr 0.002": 0.3, "no dreaming": 0.26}
    _write(tmp_path / "a", p, lifts)
    assert screening.main(tmp_path / "a") == 0
    out = capsys.readouterr().out
    assert "policy lr (PROTOCOL.md's rule): 0.004" in out
    assert "follow-up's dreaming: -0.145" in out and "two-sided Mann-Whitney" in out
    _write(tmp_path / "b", p, {"dreaming": 0.3, "dreaming, lr 0.002": 0.85})
    assert screening.main(tmp_path / "b") == 0
    assert "policy lr (PROTOCOL.md's rule): 0.002" in capsys.readouterr().out
    # an unfinished condition is named and no lr is chosen without both dreaming conditions
    _write(tmp_path / "c", p, {}, games=100)
    assert screening.main(tmp_path / "c") == 0
    out = capsys.readouterr().out
    assert "dreaming: not finished" in out and "not decided" in out

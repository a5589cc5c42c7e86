"""The confirmation's report script (docs/results/dream-confirm/report.py), written before its
results: no verdict from unfinished runs, and the pre-registered rule (shift >= 0.2 and Holm
p < 0.05 against both controls) on synthetic runs where the answer is known, and the
committed report.txt reproduced from the committed runs (their pre-registered config is the
`authors` preset of afc5ad6, before SPEC §6b)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from synthetic import RESULTS, load_script, write_done

from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.registry import get_panel

SCRIPT = RESULTS / "dream-confirm" / "report.py"


def _report():
    return load_script(SCRIPT)


def _registered(label: str):
    """The config ``label`` was pre-registered with (before SPEC §6b), as report.py checks it."""
    return _report().pre_registered_config(get_panel("dream-confirm"), label)


def _write(root: Path, lift: dict[str, float], games: int = 2000) -> None:
    p = get_panel("dream-confirm")
    rng = np.random.default_rng(0)
    for label, d in condition_dirs(p, root).items():
        rewards = -1.0 + lift.get(label, 0.0) + 0.05 * rng.standard_normal((30, games))
        write_done(d, _registered(label), rewards)  # the pre-registered config, 2000 games


def test_no_verdict_before_every_condition_has_finished(tmp_path, capsys):
    _write(tmp_path, {}, games=100)  # metrics of 100 of the config's 2000 games
    assert _report().main(tmp_path) == 1
    assert "no verdict yet" in capsys.readouterr().out


def test_no_verdict_from_runs_of_another_config_or_without_metrics(tmp_path, capsys):
    _write(tmp_path, {})
    p = get_panel("dream-confirm")
    label, d = next(iter(condition_dirs(p, tmp_path).items()))
    screened = _registered(label).model_copy(update={"realization_offset": 0})
    write_done(d, screened, np.full((30, 2000), -1.0))  # the screening seeds, not 100-129
    assert _report().main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "realization_offset" in out
    (d / "metrics.csv").unlink()  # a run that has only just started
    write_done(d, _registered(label), np.full((30, 2000), -1.0))
    (d / "metrics.csv").unlink()
    assert _report().main(tmp_path) == 1
    assert f"not finished: {label}" in capsys.readouterr().out


def test_the_verdict_follows_the_pre_registered_rule(tmp_path, capsys):
    # the branched dreams 0.5 above (a) and (b); the reward baseline 0.5 above (a) but only
    # 0.1 above its (b): it must not pay
    _write(
        tmp_path,
        {"10 short dreams of 5": 0.5, "(b) 1 equal update": 0.4, "reward baseline": 0.5},
    )
    assert _report().main(tmp_path) == 0
    out = capsys.readouterr().out
    assert "10 short dreams of 5: PAYS" in out and "HL shifts are >= 0.2 too" in out
    assert "reward baseline: does not pay" in out
    assert "Holm over 4 contrasts" in out and "reaches -0.5" in out


def test_a_condition_split_into_parts_counts_only_when_its_parts_cover_it(tmp_path, capsys):
    # the reward baseline run as part100 + part115 (what `-j 4` does): same verdict as one run
    _write(
        tmp_path, {"10 short dreams of 5": 0.5, "(b) 1 equal update": 0.4, "reward baseline": 0.5}
    )
    p = get_panel("dream-confirm")
    d = condition_dirs(p, tmp_path)["reward baseline"]
    cfg = _registered("reward baseline")
    whole = _report().main(tmp_path), capsys.readouterr().out
    for name in ("config.json", "metrics.csv", "DONE", "weights.safetensors"):
        (d / name).unlink()
    import shutil

    shutil.rmtree(d / "checkpoint")
    rng = np.random.default_rng(1)
    for offset in (100, 115):
        piece = cfg.model_copy(update={"realization_offset": offset, "realizations": 15})
        write_done(d / f"part{offset}", piece, -0.5 + 0.05 * rng.standard_normal((15, 2000)))
    split = _report().main(tmp_path), capsys.readouterr().out
    assert whole[0] == split[0] == 0
    assert (
        "reward baseline: does not pay" in whole[1] and "reward baseline: does not pay" in split[1]
    )
    # one part with the screening's seeds: refused, whatever its metrics say
    piece = cfg.model_copy(update={"realization_offset": 0, "realizations": 15})
    (d / "part115" / "config.json").write_text(piece.to_json())
    assert _report().main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "parts cover" in out


def test_todays_preset_is_not_the_pre_registered_config(tmp_path, capsys):
    # runs made with today's `authors` (SPEC §6b) are not the confirmation's: refused
    p = get_panel("dream-confirm")
    _write(tmp_path, {})
    label, d = next(iter(condition_dirs(p, tmp_path).items()))
    write_done(d, condition_config(p, label), np.full((30, 2000), -1.0))
    assert condition_config(p, label) != _registered(label)
    assert _report().main(tmp_path) == 1
    out = capsys.readouterr().out
    assert "not the pre-registered config" in out and "update_every_episode" in out


def test_the_committed_report_comes_from_the_committed_runs(capsys):
    assert _report().main(RESULTS / "dream-confirm") == 0
    assert capsys.readouterr().out == (RESULTS / "dream-confirm" / "report.txt").read_text()

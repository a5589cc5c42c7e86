"""Issue 47's confirmation report (docs/results/fair-confirm/report.py), written before any of
its runs: the three conditions come from the screening's choose.txt; no verdict while it
has no choice or a condition lacks its n x 2000 games with its pre-registered config; on
synthetic runs where the answer is known, a planted gain of a dreamer is shown (small Holm
p, the Hodges-Lehmann shift near the planted one) and no gain is "not shown"."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from synthetic import RESULTS, load_script

from biodream.experiments import curve_stats as stats
from biodream.experiments import registry as panels
from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.scheduling import condition_tasks
from biodream.experiments.studies import FAIR_FAMILIES, fair_screening

SCRIPT = RESULTS / "fair-confirm" / "report.py"
CHOSEN = {
    "no model": "no model: lr x4, 1 replays",
    "learned dreams": "learned dreams: lr x2",
    "ceiling": "ceiling: lr x1",
}
"""Three cells of the fair-screening grid (any three do: the test plants the answer)."""
N = 20
"""Realizations per condition in these tests (the real n is >= 60; fewer keep it fast)."""
GAMES = 2000
COLUMNS = (
    "realization seed game interactions reward model_xi_error model_r_error entropy "
    "agent_rate model_rate dream_return steps dream_env_steps"
).split()


@pytest.fixture(scope="module")
def report():
    return load_script(SCRIPT)


def write_choice(path: Path, n: int = N, chosen: dict[str, str] = CHOSEN) -> Path:
    """A choose.txt in choose.py's own format, its conditions the fair-screening panel's."""
    sets = fair_screening().conditions
    lines = ["Fair screening (realizations 0-9 x 1000 games, Pong RAM, --preset authors)", "..."]
    lines += [
        f"{fam}: best {label} (mean AUC -0.500), interior of lr x1-x16"
        for fam, label in chosen.items()
    ]
    lines[-1] = lines[-1].replace("interior", "on the lr edge")
    lines += ["   on the edge after 3 extensions: not shown tuned"]
    lines += ["", "The confirmation's conditions (the best cell of each family):"]
    lines += [f"   {fam}: {label}: {' '.join(sets[label])}" for fam, label in chosen.items()]
    lines += [
        "",
        "Power: pooled sd of the three chosen cells' AUC 0.500; one-sided, level 0.05/4 = "
        "0.0125, shift 0.2, power 0.8:",
        f"   normal-approximation n / (3/pi) = 125; chosen n = {n} per condition (at least 60, "
        "a multiple of 5); simulated Mann-Whitney power at n = 125 (normal AUCs, 2000 "
        "draws): 0.80",
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_run(run: Path, cfg, rewards: np.ndarray, sim: bool) -> None:
    """A finished run in the on-disk format: config.json, metrics.csv (the real columns;
    ``dream_sim_steps`` where dreams step the emulator), timing.json (8 CPU s) and DONE."""
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(cfg.to_json())
    R, G = rewards.shape
    r, g = np.meshgrid(np.arange(R), np.arange(G), indexing="ij")
    cols = [cfg.realization_offset + r, 0 * r, g, 100 * (g + 1), rewards]
    cols += [np.ones_like(rewards)] * 6 + [100 + 0 * r, 0 * r] + ([50 + 0 * r] if sim else [])
    table = np.stack([c.ravel() for c in cols], axis=1)
    header = ",".join(COLUMNS + ["dream_sim_steps"] * sim)
    np.savetxt(run / "metrics.csv", table, fmt="%.10g", delimiter=",", header=header, comments="")
    timing = {"seconds": 10.0, "games": G, "from_game": 0, "sessions": 1}
    (run / "timing.json").write_text(json.dumps({**timing, "blocks": [[0, G, 10.0, 8.0]]}))
    (run / "DONE").write_text("")


def write_runs(root: Path, panel, lift: dict[str, float], games: int = GAMES, seed: int = 0):
    """Every condition of ``panel`` under ``root``: per realization a level of -0.5 plus
    ``lift`` plus a realization effect (sd 0.3), per game noise (sd 0.5); the learner in two
    ``part<k>/`` runs, as `reproduce --parts` writes them."""
    rng = np.random.default_rng(seed)
    for label, d in condition_dirs(panel, root).items():
        cfg = condition_config(panel, label)
        level = -0.5 + lift.get(label, 0.0) + 0.3 * rng.standard_normal((N, 1))
        rewards = level + 0.5 * rng.standard_normal((N, games))
        sim = cfg.phases.branch_dynamics == "emulator"
        if label == CHOSEN["no model"]:
            for piece, part in condition_tasks(cfg, d, n_parts=2):
                lo = piece.realization_offset - cfg.realization_offset
                write_run(part, piece, rewards[lo : lo + piece.realizations], sim)
        else:
            write_run(d, cfg, rewards, sim)


def run(report, root: Path, choice: Path, capsys) -> tuple[int, str]:
    code = report.main(["--root", str(root), "--choice", str(choice)])
    return code, capsys.readouterr().out


def primary(root: Path) -> dict[str, dict[str, str]]:
    with open(root / "stats.csv", newline="") as f:
        return {row["condition"]: row for row in csv.DictReader(f)}


def test_the_panel_is_the_protocol(report, tmp_path):
    choice = report.read_choice(write_choice(tmp_path / "choose.txt"))
    assert choice.labels == CHOSEN and choice.n == N and "pooled sd" in choice.design
    assert choice.untuned == ["ceiling"]
    p = report.confirmation_panel(choice)
    assert list(p.conditions) == [CHOSEN[f] for f in FAIR_FAMILIES]
    assert p.games == 2000 and p.realizations == N and p.world == "pong-ram" and not p.paper
    cfg = {f: condition_config(p, CHOSEN[f]) for f in FAIR_FAMILIES}
    assert all(c.realization_offset == 400 and c.games == 2000 for c in cfg.values())
    learner, learned, ceiling = cfg.values()
    assert learner.agent.lr_W == 0.004 == learner.agent.lr_R_pi
    assert learner.phases.replay_updates == 1 and learner.model.freeze_after == 0
    assert learned.phases.dream_branch == 10 and learned.phases.branch_dynamics == "model"
    assert learned.agent.lr_W == 0.002 and ceiling.agent.lr_W == 0.001
    assert ceiling.phases.branch_dynamics == "emulator" == ceiling.phases.branch_reward
    dirs = condition_dirs(p, tmp_path)
    assert dirs[CHOSEN["no model"]].name == "no-model-lr-x4-1-replays"
    assert p.extra["control"] == [(CHOSEN[f], CHOSEN["no model"]) for f in FAIR_FAMILIES[1:]]


def test_a_planted_gain_is_shown_and_no_gain_is_not(report, tmp_path, capsys):
    choice = write_choice(tmp_path / "choose.txt")
    panel = report.confirmation_panel(report.read_choice(choice))
    root = tmp_path / "runs"
    write_runs(root, panel, {CHOSEN["ceiling"]: 0.5})
    code, out = run(report, root, choice, capsys)
    assert code == 0, out
    assert f"{CHOSEN['ceiling']} vs {CHOSEN['no model']}: BEATS the best-tuned learner" in out
    assert "on the AUC from game 50 and the final reward (last 250 games)" in out
    assert f"{CHOSEN['learned dreams']} vs {CHOSEN['no model']}: a gain over" in out
    assert "NOT SHOWN on either endpoint" in out and "not evidence of no effect" in out
    assert "Holm over these 4" in out and "± s.e.m." in out and "sd" in out
    assert "ceiling: not shown tuned" in out and "no model: not shown tuned" not in out
    rows = primary(root)
    ceiling, learned = rows[CHOSEN["ceiling"]], rows[CHOSEN["learned dreams"]]
    for ep in ("AUC", "final"):
        assert float(ceiling[f"{ep}_vs_learner_p_holm"]) < 1e-3
        assert abs(float(ceiling[f"{ep}_vs_learner_hl"]) - 0.5) < 0.2
        low, high = (float(ceiling[f"{ep}_vs_learner_hl_{s}"]) for s in ("low", "high"))
        assert low < 0.5 < high
        assert float(learned[f"{ep}_vs_learner_p_holm"]) > 0.05
    assert rows[CHOSEN["no model"]]["AUC_vs_learner_p_holm"] == ""  # the control
    # the shared functions: the AUC's one-sided p is biodream.experiments.curve_stats.contrasts'
    dirs = condition_dirs(panel, root)
    pair = [(CHOSEN["ceiling"], CHOSEN["no model"])]
    (same,) = stats.contrasts(dirs, pair, first_game=50)
    assert float(ceiling["AUC_vs_learner_p_one_sided"]) == pytest.approx(same.p_greater)
    assert float(ceiling["AUC_vs_learner_hl"]) == pytest.approx(same.hl_shift)
    # cost: the learner's two parts' CPU seconds, interactions and the ceiling's sim steps
    assert float(rows[CHOSEN["no model"]]["cpu_seconds"]) == 16.0
    assert float(ceiling["cpu_seconds"]) == 8.0
    assert float(ceiling["interactions_per_realization"]) == 200_000
    assert float(ceiling["dream_sim_steps_per_realization"]) == 50 * GAMES
    assert float(learned["dream_sim_steps_per_realization"]) == 0
    # no gain anywhere: nothing is shown
    flat = tmp_path / "flat"
    write_runs(flat, panel, {}, seed=1)
    code, out = run(report, flat, choice, capsys)
    assert code == 0 and "BEATS" not in out and out.count("NOT SHOWN on either endpoint") == 2
    assert all(
        float(r[f"{ep}_vs_learner_p_holm"]) > 0.05
        for r in primary(flat).values()
        if r["role"] == "dreamer"
        for ep in ("AUC", "final")
    )


def test_no_verdict_without_a_choice(report, tmp_path, capsys):
    code, out = run(report, tmp_path, tmp_path / "choose.txt", capsys)
    assert code == 1 and "has not chosen yet" in out
    asks = tmp_path / "asks.txt"
    asks.write_text("...\nno choice yet: the edge rule asks for the cells above\n")
    code, out = run(report, tmp_path, asks, capsys)
    assert code == 1 and "holds no choice yet" in out and "the edge rule asks" in out
    wrong = write_choice(tmp_path / "wrong.txt")
    wrong.write_text(wrong.read_text().replace("agent.lr_W=0.004", "agent.lr_W=0.005"))
    code, out = run(report, tmp_path, wrong, capsys)
    assert code == 1 and "not a cell of the fair-screening panel" in out


def test_the_registered_panel_must_be_the_choice(report, tmp_path, capsys, monkeypatch):
    choice = write_choice(tmp_path / "choose.txt")
    panel = report.confirmation_panel(report.read_choice(choice))
    write_runs(tmp_path, panel, {})
    monkeypatch.setattr(report, "CHOICE", choice)  # as if it were the screening's own
    monkeypatch.setitem(panels.PANELS, "fair-confirm", panel)
    assert run(report, tmp_path, choice, capsys)[0] == 0
    other = dict(panel.conditions)
    other[CHOSEN["ceiling"]] = [*other[CHOSEN["ceiling"]], "agent.lr_W=0.003"]
    monkeypatch.setitem(panels.PANELS, "fair-confirm", replace(panel, conditions=other))
    code, out = run(report, tmp_path, choice, capsys)
    assert code == 1 and "is not" in out and "conditions differ" in out


def test_no_verdict_from_a_missing_condition_or_too_few_games(report, tmp_path, capsys):
    choice = write_choice(tmp_path / "choose.txt")
    panel = report.confirmation_panel(report.read_choice(choice))
    short = tmp_path / "short"
    write_runs(short, panel, {}, games=1000)
    code, out = run(report, short, choice, capsys)
    assert code == 1 and "not finished" in out and "no verdict" in out
    assert f"{N} realizations 400-{400 + N - 1} x 2000 games" in out
    full = tmp_path / "full"
    write_runs(full, panel, {})
    d = condition_dirs(panel, full)[CHOSEN["learned dreams"]]
    for f in d.iterdir():
        f.unlink()
    d.rmdir()
    code, out = run(report, full, choice, capsys)
    assert code == 1 and f"not finished: {CHOSEN['learned dreams']}: no verdict" in out
    assert not (full / "stats.csv").exists()
    # fewer realizations than choose.txt's n: runs of another size, no verdict
    more = write_choice(tmp_path / "more.txt", n=N + 5)
    code, out = run(report, short, more, capsys)
    assert code == 1 and "no verdict" in out
    assert not (short / "stats.csv").exists()


def test_the_panel_plugin_registers_the_choice(tmp_path):
    """panel.py (``biodream --plugin``) registers report.py's panel of choose.txt; without a
    choice it fails in one line and nothing runs."""
    import shutil

    from conftest import biodream, one_line

    study = tmp_path / "fair-confirm"
    study.mkdir()
    for name in ("panel.py", "report.py"):
        shutil.copy(SCRIPT.parent / name, study / name)
    line = one_line(biodream("--plugin", study / "panel.py", "list"))
    assert "has not chosen yet" in line
    (tmp_path / "fair-screening").mkdir()
    write_choice(tmp_path / "fair-screening" / "choose.txt")
    p = biodream("--plugin", study / "panel.py", "reproduce", "fair-confirm", "--status",
                 "--out", tmp_path / "runs")  # fmt: skip
    assert p.returncode == 0, p.stderr
    for label in CHOSEN.values():
        assert label in p.stdout
    assert f"0/{2000}" in p.stdout and not (tmp_path / "runs").exists()

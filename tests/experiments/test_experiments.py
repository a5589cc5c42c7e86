"""Panels as data, the run directories of run_panel, and the statistics of learning curves."""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from synthetic import write_done, write_metrics

from biodream.core.config import known_keys, resolve
from biodream.experiments import curve_stats as stats
from biodream.experiments import registry as panels
from biodream.experiments import runner as experiments
from biodream.experiments import scheduling
from biodream.experiments.panels import (
    ExperimentError,
    Panel,
    condition_config,
    condition_dirs,
    slug,
)
from biodream.experiments.registry import PANELS
from biodream.experiments.runner import run_panel
from biodream.experiments.scheduling import condition_tasks
from biodream.run.directory import RECORD_FILES, done_record

# --------------------------------------------------------------------------- panels

EXPECTED = {
    "fig1c", "fig1d", "fig2a", "fig2b", "fig2c", "fig2d", "fig2e", "fig3b", "fig3c",
    "fig3d", "pong-pixels", "fig4a", "fig4b", "dream-variants", "dream-readouts", "dream-critic",
    "dream-confirm", "ceiling-screening", "learner-sweep", "dynapse", "dynapse-confirm",
    "ceiling-confirm", "fair-screening",
}  # fmt: skip


def test_every_panel_of_experiments_md_is_declared():
    assert set(PANELS) == EXPECTED
    # `reproduce all` runs the paper's panels, not this project's studies (issue 15)
    assert {n for n, p in PANELS.items() if not p.paper} == {
        "dream-variants", "dream-readouts", "dream-critic", "dream-confirm",
        "ceiling-screening", "learner-sweep", "dynapse", "dynapse-confirm", "ceiling-confirm",
        "fair-screening",
    }  # fmt: skip
    here = Path(__file__).resolve().parents
    docs = [p / "shared" / "EXPERIMENTS.md" for p in (here[1], here[2])]
    for doc in [d for d in docs if d.exists()][:1]:
        # the table's rows name "Fig 2C", "Fig 1D, 2A", "Pong pixels"
        rows = re.findall(r"^\| (Fig [^|]+?|Pong pixels) +\|", doc.read_text(), re.M)
        assert len(rows) >= 11
        for row in rows:
            names = (
                ["pong-pixels"]
                if row == "Pong pixels"
                else ["fig" + part.strip().lower() for part in row[4:].split(",")]
            )
            assert set(names) <= set(PANELS), row


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_panel_declarations_resolve(name):
    from biodream.experiments.figures import PLOTS

    p = PANELS[name]
    assert p.name == name and p.title and p.reports and p.conditions
    assert p.plot in PLOTS
    valid = set(known_keys())
    for label, overrides in p.conditions.items():
        for o in overrides:
            assert o.split("=")[0] in valid, (name, o)
        for preset in ("authors", "paper", "debug"):
            cfg = condition_config(p, label, preset=preset)
            assert cfg.world == p.world and cfg.realizations == p.realizations
            assert cfg.games == p.games
        if p.inspection:
            assert cfg.record == [p.games - 1]  # the last game (and its dream) recorded
    assert len(set(condition_dirs(p, Path("x")).values())) == len(p.conditions)


def _cfgs(name: str):
    p = PANELS[name]
    return {label: condition_config(p, label) for label in p.conditions}


def test_protocols_match_the_paper():
    c = _cfgs("fig2c")
    assert sorted(x.phases.n_dreams for x in c.values()) == [0, 1]
    (d,) = _cfgs("fig2d").values()
    assert not d.agent.learn_awake and d.agent.learn_dream and d.phases.n_dreams == 1
    (e,) = _cfgs("fig2e").values()
    assert not e.agent.learn_awake and e.phases.n_dreams == 1
    assert e.model.freeze_after == 40 * 5000
    assert e.games * e.phases.T >= 1.5 * e.model.freeze_after  # runs well past the freeze
    c3 = _cfgs("fig3c")
    assert sorted(x.phases.n_fut for x in c3.values()) == [0, 1]
    assert all(x.phases.n_dreams == 0 for x in c3.values())
    d3 = list(_cfgs("fig3d").values())
    plans = sorted(x.phases.n_fut for x in d3 if x.phases.n_dreams == 0)
    assert plans == [1, 2, 4, 8]
    assert [x.phases.n_fut for x in d3 if x.phases.n_dreams == 1] == [0]
    assert {x.world for x in _cfgs("pong-pixels").values()} == {"pong-pixels"}
    a4 = list(_cfgs("fig4a").values())
    assert {x.world for x in a4} == {"boxing-pixels"}
    assert sorted((x.phases.n_dreams, x.phases.n_fut, x.phases.replay_updates) for x in a4) == [
        (0, 0, 0), (0, 0, 1), (0, 1, 0), (0, 8, 0), (1, 0, 0)
    ]  # fmt: skip
    (b3,) = _cfgs("fig3b").values()
    assert b3.phases.n_fut > 0
    for name in ("fig1d", "fig2a", "fig2b", "fig4b"):
        (cfg,) = _cfgs(name).values()
        assert cfg.phases.n_dreams >= 1 and cfg.games > cfg.agent.start_learn


def test_overrides_reach_the_config():
    p = PANELS["fig2b"]
    cfg = condition_config(
        p, "dreaming", games=60, preset="debug", extra_overrides=["model.lr_W=0.002"], device="cpu"
    )
    assert cfg.record == [59] and cfg.model.lr_W == 0.002 and cfg.agent.N == 32


def test_list_panels_names_every_panel():
    text = panels.list_panels()
    for name in PANELS:
        assert re.search(rf"^{re.escape(name)}\s", text, re.M)


def test_unknown_panel_is_a_clear_error():
    with pytest.raises(ExperimentError, match="fig2c"):
        panels.get_panel("fig9z")


# --------------------------------------------------------------------------- run directories


class CountingTrain:
    """Stands in for training (skip logic only): records calls, writes a finished run."""

    def __init__(self):
        self.calls = []

    def __call__(self, cfg, out_dir, progress, log_dir=None):
        self.calls.append((cfg.realization_offset, cfg.realizations, Path(out_dir)))
        rng = np.random.default_rng(cfg.realization_offset)
        write_done(Path(out_dir), cfg, rng.normal(size=(cfg.realizations, cfg.games)))
        return Path(out_dir)


@pytest.fixture
def counting(monkeypatch):
    fake = CountingTrain()
    monkeypatch.setattr(scheduling, "_train", fake)
    return fake


TINY = Panel(
    name="fig2c",  # drawn as fig2c
    title="t",
    world="pong-ram",
    conditions={"no dreaming": ["phases.n_dreams=0"], "dreaming": ["phases.n_dreams=1"]},
    realizations=3,
    games=60,
    plot="curves",
    reports="-",
)


def test_done_conditions_are_skipped(tmp_path, counting):
    run_panel(TINY, tmp_path, preset="debug", progress=False)
    assert len(counting.calls) == 2
    assert (tmp_path / "fig2c.png").exists() and (tmp_path / "stats.csv").exists()
    run_panel(TINY, tmp_path, preset="debug", progress=False)
    assert len(counting.calls) == 2  # both DONE with the same config: nothing trained
    run_panel(TINY, tmp_path, preset="debug", progress=False, device="cpu", jobs=4)
    assert len(counting.calls) == 2  # the device and jobs do not change what is computed


def test_an_unfinished_condition_is_trained_again(tmp_path, counting):
    run_panel(TINY, tmp_path, preset="debug", progress=False)
    (tmp_path / "dreaming" / "DONE").unlink()
    run_panel(TINY, tmp_path, preset="debug", progress=False)
    assert [c[2].name for c in counting.calls[2:]] == ["dreaming"]


def test_a_different_config_raises_and_touches_nothing(tmp_path, counting):
    run_panel(TINY, tmp_path, preset="debug", progress=False)
    before = (tmp_path / "dreaming" / "metrics.csv").read_bytes()
    with pytest.raises(ExperimentError, match=r"another config.*games: 60 -> 61"):
        run_panel(TINY, tmp_path, games=61, preset="debug", progress=False)
    with pytest.raises(ExperimentError, match="agent.N"):
        run_panel(TINY, tmp_path, preset="authors", progress=False)
    assert (tmp_path / "dreaming" / "metrics.csv").read_bytes() == before
    assert len(counting.calls) == 2


def test_realizations_split_into_parts(tmp_path):
    cfg = resolve("debug", realizations=5)
    tasks = condition_tasks(cfg, tmp_path, n_parts=3)
    assert [(c.realization_offset, c.realizations, d.name) for c, d in tasks] == [
        (0, 1, "part0"),
        (1, 2, "part1"),
        (3, 2, "part3"),
    ]
    for c, d in tasks[:2]:
        write_done(d, c, np.zeros((c.realizations, 4)))
    # a rerun keeps the saved split whatever n_parts says; finished parts are skipped
    again = condition_tasks(cfg, tmp_path, n_parts=1)
    assert [(c.realization_offset, d.name) for c, d in again] == [(3, "part3")]
    # more realizations: the finished ones are kept (same seed, same numbers), gaps filled
    # where the split of all 6 into 2 would cut them (0-2, 3-5), not in smaller pieces
    more = condition_tasks(resolve("debug", realizations=6), tmp_path, n_parts=2)
    assert [(c.realization_offset, c.realizations) for c, _ in more] == [(3, 3)]
    more = condition_tasks(resolve("debug", realizations=9), tmp_path, n_parts=3)
    assert [(c.realization_offset, c.realizations) for c, _ in more] == [(3, 3), (6, 3)]
    # parts beyond the realizations asked for are an error
    with pytest.raises(ExperimentError, match="realizations"):
        condition_tasks(resolve("debug", realizations=2), tmp_path)


def test_a_resume_with_the_same_parts_makes_the_parts_first_meant(tmp_path):
    # Fig 4A's case: 10 realizations in 5 parts, 4 recorded; the last gap is one part of 2
    cfg = resolve("debug", realizations=10)
    tasks = condition_tasks(cfg, tmp_path, n_parts=5)
    assert [c.realization_offset for c, _ in tasks] == [0, 2, 4, 6, 8]
    for c, d in tasks[:4]:
        write_done(d, c, np.zeros((c.realizations, 4)))
    left = condition_tasks(cfg, tmp_path, n_parts=5)
    assert [(c.realization_offset, c.realizations, d.name) for c, d in left] == [(8, 2, "part8")]


def test_split_runs_merge_in_the_loader(tmp_path):
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(5, 70))
    write_metrics(tmp_path / "part0" / "metrics.csv", rewards[:2])
    write_metrics(tmp_path / "part2" / "metrics.csv", rewards[2:], offset=2)
    m = stats.load_metrics(tmp_path)
    assert m.realization.tolist() == [0, 1, 2, 3, 4] and m.n_games == 70
    np.testing.assert_array_equal(m.reward, rewards)
    write_metrics(tmp_path / "part1" / "metrics.csv", rewards[1:2], offset=1)
    with pytest.raises(stats.StatsError, match="appears twice"):
        stats.load_metrics(tmp_path)


def test_the_loader_reads_a_plain_table_in_one_go_as_row_by_row(tmp_path, monkeypatch):
    """metrics.csv with empty cells (NaN) and CRLF line ends: numpy's one-go parse gives what
    the row-by-row reader gives; damage is still named by line, and a last row cut short
    by a kill is left out."""
    head = "realization,seed,game,interactions,reward,dream_return"
    rows = ["0,7,0,100,-1.0,", "0,7,1,200,0.5,0.25", "1,8,0,100,,", "1,8,1,200,-2.0,1e-3"]
    (tmp_path / "metrics.csv").write_text("\r\n".join([head, *rows]) + "\r\n")
    fast = stats.load_metrics(tmp_path)
    slow_calls = []
    real_slow = stats._rows_one_by_one

    def no_numpy(*a, **k):
        raise ValueError("forced: read row by row")

    monkeypatch.setattr(stats.np, "loadtxt", no_numpy)
    monkeypatch.setattr(stats, "_rows_one_by_one", lambda *a: slow_calls.append(1) or real_slow(*a))
    slow = stats.load_metrics(tmp_path)
    monkeypatch.undo()
    assert slow_calls and list(fast.columns) == list(slow.columns)
    for k in fast.columns:
        np.testing.assert_array_equal(fast.columns[k], slow.columns[k])
    assert np.isnan(fast.columns["dream_return"][0, 0]) and np.isnan(fast.reward[1, 0])
    assert fast.columns["dream_return"][1, 1] == 1e-3
    m = tmp_path / "metrics.csv"
    for body, match in (
        ([rows[0], "0,7,1,2x0,0.5,", rows[2]], "line 3: '2x0' is not a number"),
        ([rows[0], "0,7,1,200", rows[2]], "line 3: not one cell per column"),
        ([rows[0], "0,7,1.5,200,0.5,", rows[2]], "line 3: realization and game must be"),
        ([rows[0], rows[1], rows[0]], "realization 0 game 0 appears twice"),
    ):
        m.write_text("\n".join([head, *body]) + "\n")
        with pytest.raises(stats.StatsError, match=match):
            stats.load_metrics(tmp_path)
    m.write_text("\n".join([head, *rows, "1,8,2,3"]))  # the last row cut short
    assert stats.load_metrics(tmp_path).n_games == 2


def test_unfinished_realizations_are_cut_to_common_games(tmp_path):
    write_metrics(tmp_path / "part0" / "metrics.csv", np.ones((1, 10)))
    write_metrics(tmp_path / "part1" / "metrics.csv", np.ones((1, 7)), offset=1)
    assert stats.load_metrics(tmp_path).n_games == 7


# --------------------------------------------------------------------------- statistics


def _metrics(rewards: np.ndarray, steps: int = 100) -> stats.RunMetrics:
    R, G = rewards.shape
    inter = np.tile((np.arange(G) + 1.0) * steps, (R, 1))
    return stats.RunMetrics(
        np.arange(R), np.arange(G), {"reward": np.asarray(rewards, float), "interactions": inter}
    )


def test_blocks_final_reward_and_auc_on_a_hand_made_curve():
    # games 0-99 reward -1, games 100-299 reward +0.5: 6 blocks of 50 games
    r = np.where(np.arange(300) < 100, -1.0, 0.5)[None, :].repeat(2, axis=0)
    m = _metrics(r)
    x, y, x_r = stats.block_curve(m)
    np.testing.assert_allclose(x, [1, 2, 3, 4, 5, 6])  # 50 games x 100 = 5000 per block
    np.testing.assert_allclose(y[0], [-1, -1, 0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(stats.final_reward(m), [0.5 * 200 / 250 - 50 / 250] * 2)
    np.testing.assert_allclose(stats.auc(m), [(2 * -1 + 4 * 0.5) / 6] * 2)
    np.testing.assert_allclose(stats.interactions_to_threshold(m, 0.0), [15000, 15000])
    assert np.isnan(stats.interactions_to_threshold(m, 0.6)).all()  # never reached


def test_threshold_crossing_per_realization_uses_its_own_interactions():
    r = np.full((2, 100), -1.0)
    r[0, 50:] = 1.0  # realization 0 reaches 0 in its 2nd block
    m = _metrics(r)
    m.interactions[0] *= 1.2  # realization 0 ran 120 steps per game
    cross = stats.interactions_to_threshold(m, 0.0)
    assert cross[0] == pytest.approx(100 * 120) and math.isnan(cross[1])
    row = stats.condition_stats("c", m, 0.0)
    assert row.reached == 1
    assert row.crossing_mean_curve == pytest.approx(11000)  # block 1 mean (1 - 1) / 2 >= 0
    assert math.isnan(row.crossing_median)  # median of (12000, never) is never


def test_incomplete_last_block_averages_what_it_has():
    m = _metrics(np.arange(60.0)[None, :])
    x, y, _ = stats.block_curve(m)
    np.testing.assert_allclose(y[0], [np.arange(50).mean(), np.arange(50, 60).mean()])
    np.testing.assert_allclose(x, [5000 / 5000, 6000 / 5000])


def _population(rate: float, R: int = 10, G: int = 500, seed: int = 0) -> stats.RunMetrics:
    rng = np.random.default_rng(seed)
    g = np.arange(G)
    return _metrics(-1.5 + 2 * (1 - np.exp(-rate * g)) + 0.5 * rng.standard_normal((R, G)))


def test_auc_from_a_first_game_drops_the_earlier_blocks():
    r = np.where(np.arange(300) < 100, -1.0, 0.5)[None, :].repeat(2, axis=0)
    np.testing.assert_allclose(stats.auc(_metrics(r), first_game=50), [(-1 + 4 * 0.5) / 5] * 2)
    np.testing.assert_allclose(stats.auc(_metrics(r), first_game=51), [0.5] * 2)  # from 100
    with pytest.raises(stats.StatsError, match="no 50-game block"):
        stats.auc(_metrics(r), first_game=300)


def test_u_distribution_is_exact():
    # m = n = 2: U = 0..4 with 1, 1, 2, 1, 1 of the 6 orderings
    np.testing.assert_allclose(stats.u_distribution(2, 2) * 6, [1, 1, 2, 1, 1])
    # the tabled two-sided 5 % critical value for 10 vs 10 is U = 23
    cdf = np.cumsum(stats.u_distribution(10, 10))
    assert cdf[23] <= 0.025 < cdf[24]
    # scipy's exact one-sided p at the observed U agrees
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(1)
    a, b = rng.normal(size=7), rng.normal(size=9) + 0.5
    u = mannwhitneyu(a, b, method="exact", alternative="less")
    assert np.cumsum(stats.u_distribution(7, 9))[int(u.statistic)] == pytest.approx(u.pvalue)


def test_hodges_lehmann_shift_and_interval():
    a, b = np.arange(10.0) + 0.5, np.arange(10.0)
    shift, lo, hi = stats.hodges_lehmann(a, b)
    # differences 0.5 + (i - j); the interval is D_(24), D_(77) of the 100 sorted ones
    assert (shift, lo, hi) == (0.5, -2.5, 3.5)
    shift, lo, hi = stats.hodges_lehmann(a + 100, b)
    assert lo > 0 and shift == 100.5


def test_holm_is_step_down_and_monotone():
    adj = stats.holm({"a": 0.01, "b": 0.04, "c": 0.03})
    assert adj == pytest.approx({"a": 0.03, "c": 0.06, "b": 0.06})
    assert stats.holm({"a": 0.6, "b": 0.7}) == {"a": 1.0, "b": 1.0}


def test_contrasts_against_a_control():
    ctrl, better, same = _population(0.0), _population(0.3, seed=1), _population(0.0, seed=2)
    rows = stats.contrasts({"control": ctrl, "better": better, "same": same}, "control")
    by = {r.condition: r for r in rows}
    assert set(by) == {"better", "same"}
    assert by["better"].p_holm < 0.05 < by["same"].p_holm
    assert by["better"].hl_low > 0 and by["better"].shift_mean > 0
    assert by["better"].p_holm == pytest.approx(2 * by["better"].p_greater)  # the smaller p
    text = stats.format_contrasts(rows)
    assert "better" in text and "Holm over 2 contrasts" in text
    with pytest.raises(stats.StatsError, match="control 'nope'"):
        stats.contrasts({"control": ctrl}, "nope")


def test_mann_whitney_separates_clearly_different_conditions():
    table = stats.summarize({"slow": _population(0.002, seed=1), "fast": _population(0.02, seed=2)})
    assert table.p_auc[("slow", "fast")] < 0.01
    slow, fast = table.rows
    assert fast.auc_mean > slow.auc_mean and fast.final_mean > slow.final_mean


def test_mann_whitney_does_not_separate_one_distribution():
    table = stats.summarize({"a": _population(0.01, seed=3), "b": _population(0.01, seed=4)})
    assert table.p_auc[("a", "b")] > 0.05


def test_mean_sem():
    mean, sem = stats.mean_sem(np.array([1.0, 2.0, 3.0, 4.0]))
    assert mean == 2.5 and sem == pytest.approx(np.std([1, 2, 3, 4], ddof=1) / 2)
    assert math.isnan(stats.mean_sem(np.array([1.0]))[1])


def test_stats_csv_and_table(tmp_path):
    table = stats.summarize({"slow": _population(0.002, seed=1), "fast": _population(0.02, seed=2)})
    path = stats.write_stats(table, tmp_path / "stats.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["condition"] for r in rows] == ["slow", "fast"]
    assert float(rows[0]["p_auc_vs:fast"]) == pytest.approx(table.p_auc[("slow", "fast")])
    assert rows[0]["p_auc_vs:slow"] == ""  # no test of a condition against itself
    text = stats.format_table(table)
    assert "slow" in text and "fast" in text and "Mann-Whitney" in text
    head, _, first = text.splitlines()[:3]
    col = head.index("final reward")
    assert first[col - 2 : col] == "  " and first[col] != " "  # columns aligned


def test_missing_metrics_is_a_clear_error(tmp_path):
    with pytest.raises(stats.StatsError, match="no metrics.csv"):
        stats.load_metrics(tmp_path)


# --------------------------------------------------------------------------- end to end


def test_run_panel_end_to_end(tmp_path):
    """Real training (debug sizes): fig2c's two conditions, its figure and stats.csv."""
    pytest.importorskip("biodream.run.training")
    out = run_panel(
        PANELS["fig2c"], tmp_path, realizations=2, games=3, preset="debug", progress=False
    )
    assert out == tmp_path
    for d in condition_dirs(PANELS["fig2c"], tmp_path).values():
        assert (d / "DONE").exists() and stats.load_metrics(d).reward.shape == (2, 3)
    assert (tmp_path / "fig2c.png").stat().st_size > 1000
    assert (tmp_path / "fig2c.pdf").stat().st_size > 1000
    with open(tmp_path / "stats.csv", newline="") as f:
        assert [r["condition"] for r in csv.DictReader(f)] == ["no dreaming", "dreaming"]

    # the same condition split over two processes gives the same numbers
    one = Panel(
        name="fig2c",
        title="t",
        world="pong-ram",
        plot="curves",
        reports="-",
        conditions={"dreaming": PANELS["fig2c"].conditions["dreaming"]},
    )
    run_panel(
        one, tmp_path / "split", realizations=2, games=3, preset="debug", jobs=2, progress=False
    )
    assert sorted(p.name for p in (tmp_path / "split" / "dreaming").iterdir()) == ["part0", "part1"]
    a = stats.load_metrics(tmp_path / "dreaming")
    b = stats.load_metrics(tmp_path / "split" / "dreaming")
    for name in ("reward", "interactions", "model_xi_error", "entropy", "dream_return"):
        np.testing.assert_array_equal(a.columns[name], b.columns[name], err_msg=name)


def test_inspection_figures_from_real_records(tmp_path):
    """One real recorded run (dreams and plans) feeds every Pong inspection figure."""
    pytest.importorskip("biodream.run.training")
    both = Panel(
        name="fig3b",
        title="t",
        world="pong-ram",
        plot="planning",
        reports="-",
        realizations=1,
        games=3,
        extra={"record": "last"},
        conditions={"planning": ["phases.n_dreams=1", "phases.n_fut=2"]},
    )
    run_panel(both, tmp_path, preset="debug", progress=False)
    rec = np.load(tmp_path / "planning" / "records" / "dream_2.npz")
    assert rec["agent.s"].ndim == 3 and rec["xi"].shape[-1] == 4
    for name in ("fig1c", "fig1d", "fig2a", "fig2b"):
        (label,) = PANELS[name].conditions
        link = tmp_path / panels.slug(label)
        if not link.exists():
            link.symlink_to(tmp_path / "planning")
        paths = experiments.redraw(name, tmp_path, quiet=True)
        assert all(p.stat().st_size > 1000 for p in paths), name


def test_an_unfinished_run_on_another_device_is_not_resumed(tmp_path):
    cfg = resolve("debug", realizations=2)
    write_done(tmp_path, cfg, np.zeros((2, 4)))
    assert condition_tasks(cfg.model_copy(update={"device": "cuda"}), tmp_path) == []
    (tmp_path / "DONE").unlink()
    with pytest.raises(ExperimentError, match="device"):
        condition_tasks(cfg.model_copy(update={"device": "cuda"}), tmp_path)


# --------------------------------------------------------------------------- shared runs


def test_conditions_two_panels_share_train_once(tmp_path, counting):
    """Fig 3C's "no planning" has Fig 2C's "no dreaming" config: one training, one copy."""
    panels = [(PANELS[n], tmp_path / n) for n in ("fig2c", "fig3c")]
    experiments.run_panels(
        panels, tmp_path, realizations=2, games=5, preset="debug", progress=False
    )
    trained = [c[2].relative_to(tmp_path).as_posix() for c in counting.calls]
    assert sorted(trained) == ["fig2c/dreaming", "fig2c/no-dreaming", "fig3c/planning-n-fut-1"]
    assert trained[-1] == "fig2c/no-dreaming"  # the cheapest (awake only) starts last
    copy = tmp_path / "fig3c" / "no-planning"
    assert (copy / "DONE").exists() and "fig2c/no-dreaming" in (copy / "REUSED").read_text()
    src = (tmp_path / "fig2c" / "no-dreaming" / "metrics.csv").read_bytes()
    assert (copy / "metrics.csv").read_bytes() == src
    assert (tmp_path / "fig3c" / "fig3c.png").exists()


def test_listed_order_runs_the_conditions_as_declared(tmp_path, counting):
    """--order listed: panel by panel, each panel's conditions in their order (control
    first), instead of the longest first."""
    panels = [(PANELS[n], tmp_path / n) for n in ("fig2c", "fig3c")]
    experiments.run_panels(
        panels, tmp_path, realizations=2, games=5, preset="debug", progress=False,
        order="listed",
    )  # fmt: skip
    trained = [c[2].relative_to(tmp_path).as_posix() for c in counting.calls]
    assert trained == ["fig2c/no-dreaming", "fig2c/dreaming", "fig3c/planning-n-fut-1"]
    with pytest.raises(ExperimentError, match="order .fast."):
        experiments.run_panels(panels, tmp_path, progress=False, order="fast")


def test_a_finished_sibling_panel_is_reused_not_retrained(tmp_path, counting):
    run_panel(
        PANELS["fig2c"], tmp_path / "fig2c", realizations=2, games=5, preset="debug", progress=False
    )
    run_panel(
        PANELS["fig3d"], tmp_path / "fig3d", realizations=2, games=5, preset="debug", progress=False
    )
    trained = [c[2].relative_to(tmp_path).as_posix() for c in counting.calls[2:]]
    assert sorted(trained) == [f"fig3d/planning-n-fut-{n}" for n in (1, 2, 4, 8)]
    assert (tmp_path / "fig3d" / "dreaming" / "REUSED").exists()
    # another config is never reused: a different seed trains everything again
    run_panel(
        PANELS["fig3c"],
        tmp_path / "fig3c",
        realizations=2,
        games=5,
        preset="debug",
        progress=False,
        extra_overrides=["seed=1"],
    )
    assert len(counting.calls) == 2 + 4 + 2
    assert not (tmp_path / "fig3c" / "no-planning" / "REUSED").exists()


def _record(run: Path, dst: Path) -> None:
    """What docs/results commits of a finished run: its DONE (with checksums), config, data."""

    (run / "DONE").write_text(done_record(run))  # the checksummed DONE of runs since issue 27
    dst.mkdir(parents=True)
    for name in RECORD_FILES:
        if (run / name).exists():
            (dst / name).write_bytes((run / name).read_bytes())


def test_a_committed_record_counts_as_done_and_a_damaged_one_does_not(tmp_path, counting):
    run_panel(TINY, tmp_path / "a", preset="debug", progress=False)
    for d in condition_dirs(TINY, tmp_path / "a").values():
        _record(d, tmp_path / "rec" / d.name)
    out = tmp_path / "b"
    run_panel(TINY, out, preset="debug", progress=False, recorded=tmp_path / "rec")
    assert len(counting.calls) == 2  # nothing trained: both came from the records
    for label, d in condition_dirs(TINY, out).items():
        assert not (d / "weights.safetensors").exists() and (d / "REUSED").exists()
        a = stats.load_metrics(tmp_path / "a" / d.name).reward
        np.testing.assert_array_equal(stats.load_metrics(d).reward, a, err_msg=label)
    assert (out / "stats.csv").exists()
    run_panel(TINY, out, preset="debug", progress=False)  # a rerun keeps them as done
    # saving records again keeps those there; another run's record is never written over them
    before = (tmp_path / "rec" / "dreaming" / "DONE").read_bytes()
    assert scheduling.save_records(condition_dirs(TINY, tmp_path / "a"),
                                   condition_dirs(TINY, tmp_path / "rec")) == []  # fmt: skip
    other = tmp_path / "x" / "dreaming"
    write_done(other, resolve("debug", realizations=3, games=60), np.ones((3, 60)))
    (other / "DONE").write_text(done_record(other))
    assert (
        scheduling.save_records({"dreaming": other}, condition_dirs(TINY, tmp_path / "rec")) == []
    )
    assert (tmp_path / "rec" / "dreaming" / "DONE").read_bytes() == before
    assert len(counting.calls) == 2
    # a record of another config, or one whose data was edited, is trained here instead
    with (tmp_path / "rec" / "dreaming" / "metrics.csv").open("a") as f:
        f.write("\n")  # the same rows, other bytes: DONE's checksum no longer holds
    run_panel(TINY, tmp_path / "c", preset="debug", progress=False, recorded=tmp_path / "rec")
    assert [c[2].name for c in counting.calls[2:]] == ["dreaming"]
    run_panel(TINY, tmp_path / "d", preset="debug", progress=False, recorded=tmp_path / "rec",
              extra_overrides=["seed=1"])  # fmt: skip
    assert len(counting.calls) == 3 + 2


def test_recorded_parts_are_kept_and_only_the_missing_ones_train(tmp_path, counting):
    cfg = condition_config(TINY, "dreaming", None, None, "debug", (), "cpu", None)
    piece = cfg.model_copy(update={"realization_offset": 1, "realizations": 1})
    write_done(tmp_path / "a" / "part1", piece, np.ones((1, piece.games)))
    _record(tmp_path / "a" / "part1", tmp_path / "rec" / "dreaming" / "part1")
    run_panel(TINY, tmp_path / "b", preset="debug", progress=False, recorded=tmp_path / "rec")
    trained = sorted(c[2].relative_to(tmp_path / "b").as_posix() for c in counting.calls)
    assert trained == ["dreaming/part0", "dreaming/part2", "no-dreaming"]  # the gaps only
    # and each run trained here was recorded there as it finished (DONE last, with checksums)
    assert sorted(p.name for p in (tmp_path / "rec" / "dreaming").iterdir()) == [
        "part0", "part1", "part2"]  # fmt: skip
    assert (tmp_path / "rec" / "no-dreaming" / "metrics.csv").exists()
    assert (tmp_path / "b" / "dreaming" / "part1" / "REUSED").exists()
    reward = stats.load_metrics(tmp_path / "b" / "dreaming").reward
    assert reward.shape == (3, TINY.games) and (reward[1] == 1).all()
    # a recorded part outside the condition's realizations stands for none of them
    far = cfg.model_copy(update={"realization_offset": 7, "realizations": 1})
    write_done(tmp_path / "a" / "part7", far, np.ones((1, far.games)))
    _record(tmp_path / "a" / "part7", tmp_path / "rec2" / "dreaming" / "part7")
    run_panel(TINY, tmp_path / "c", preset="debug", progress=False, recorded=tmp_path / "rec2")
    assert not (tmp_path / "c" / "dreaming" / "part7").exists()


def test_parts_split_a_condition_whatever_the_jobs(tmp_path, counting):
    run_panel(TINY, tmp_path, preset="debug", progress=False, parts=3)
    trained = sorted(c[2].relative_to(tmp_path).as_posix() for c in counting.calls)
    assert trained == [f"{c}/part{k}" for c in ("dreaming", "no-dreaming") for k in range(3)]
    assert stats.load_metrics(tmp_path / "dreaming").reward.shape == (3, TINY.games)


def test_select_conditions_by_label_or_slug():
    fig2d, fig3d = PANELS["fig2d"], PANELS["fig3d"]
    out = panels.select_conditions([fig2d, fig3d], skip=["planning-n-fut-8"])
    assert [p.name for p in out] == ["fig2d", "fig3d"] and out[0] is fig2d
    assert "planning n_fut=8" not in out[1].conditions and len(out[1].conditions) == 4
    out = panels.select_conditions([fig2d, fig3d], only=["planning n_fut=2"])
    assert [(p.name, list(p.conditions)) for p in out] == [("fig3d", ["planning n_fut=2"])]
    with pytest.raises(ExperimentError, match=r"no condition 'nope'.*planning-n-fut-2"):
        panels.select_conditions([fig3d], only=["nope"])
    # --only's order is the order they run in with --order listed
    backwards = list(reversed(fig3d.conditions))
    (out,) = panels.select_conditions([fig3d], only=[slug(backwards[0]), *backwards[1:]])
    assert list(out.conditions) == backwards
    assert panels.select_conditions([fig3d], only=list(fig3d.conditions))[0] is fig3d


def test_dream_variants_panel_runs(tmp_path):
    """Issue 15's screening panel with tiny budgets: every condition trains (debug sizes,
    1 realization x 3 games), is drawn and gets its stats row; each variant's option is on."""
    p = PANELS["dream-variants"]
    cfgs = _cfgs("dream-variants")
    assert p.games == 1000 and p.realizations == 10 and p.world == "pong-ram"
    none, gated = cfgs["no dreaming"].phases, cfgs["gated dreams"].phases
    assert none.n_dreams == 0 and none.dream_branch == 0
    assert cfgs["reward baseline"].phases.dream_baseline == 0.99
    assert gated.dream_gate and gated.dream_stop_out_of_play
    assert cfgs["10 short dreams of 5"].phases.dream_branch == 10
    assert [c.agent.dream_adam for c in cfgs.values()].count(True) == 3
    run_panel(p, tmp_path, realizations=1, games=3, preset="debug", progress=False)
    for label, d in condition_dirs(p, tmp_path).items():
        assert (d / "DONE").exists(), label
        m = stats.load_metrics(d)
        assert m.reward.shape == (1, 3), label
        has_dreams = label != "no dreaming"
        assert np.isfinite(m.columns["dream_return"][:, 1:]).all() == has_dreams, label
    with open(tmp_path / "stats.csv", newline="") as f:
        assert [r["condition"] for r in csv.DictReader(f)] == list(p.conditions)


def test_a_study_panel_writes_its_contrasts(tmp_path):
    """Issue 15's studies test every condition against their first (the control), on the AUC
    from game 50: contrasts.txt beside stats.txt."""
    p = panels.get_panel("dream-critic")
    assert p.extra["control"] == next(iter(p.conditions)) and p.extra["first_game"] == 50
    rng = np.random.default_rng(0)
    for i, (label, d) in enumerate(condition_dirs(p, tmp_path).items()):
        rewards = -1.0 + 0.3 * i + 0.1 * rng.standard_normal((10, 200))
        write_done(d, condition_config(p, label, realizations=10, games=200), rewards)
    experiments.redraw("dream-critic", tmp_path, quiet=True)
    text = (tmp_path / "contrasts.txt").read_text()
    others = list(p.conditions)[1:]
    assert all(label in text for label in others) and "Holm over 2 contrasts" in text
    assert "from game 50" in text
    assert (tmp_path / "dream-critic.png").stat().st_size > 0  # plot_study: curves + AUC dots
    # an unfinished condition (150 of 200 games) is left out of the contrasts, and said so
    last = condition_dirs(p, tmp_path)[others[-1]]
    lines = (last / "metrics.csv").read_text().splitlines()
    (last / "metrics.csv").write_text("\n".join(lines[: 1 + 10 * 150]) + "\n")
    experiments.redraw("dream-critic", tmp_path, quiet=True)
    text = (tmp_path / "contrasts.txt").read_text()
    assert "Holm over 1 contrasts" in text and f"left out: {others[-1]}" in text


def test_fig4a_keeps_its_registered_contrasts_and_adds_the_equal_update_apart(tmp_path):
    """Issue 30: Fig 4A's five conditions; contrasts.txt holds the pre-registered family
    (dreaming and both plannings against no dreaming, Holm over those three) and, in a
    second table with its own Holm, dreaming against the equal-updates control."""
    p = panels.get_panel("fig4a")
    equal = "no dreaming, 1 equal update"
    assert len(p.conditions) == 5 and equal in p.conditions
    rng = np.random.default_rng(0)
    for i, (label, d) in enumerate(condition_dirs(p, tmp_path).items()):
        cfg = condition_config(p, label, realizations=10, games=200, preset="debug")
        write_done(d, cfg, -1.0 + 0.2 * i + 0.1 * rng.standard_normal((10, 200)))
    experiments.redraw(p, tmp_path, quiet=True)
    first, second = (tmp_path / "contrasts.txt").read_text().split("secondary, descriptive")
    assert "Holm over 3 contrasts" in first and equal not in first
    assert "planning n_fut=8" in first and "Holm over 2 contrasts" in second
    rows = [" ".join(line.split()) for line in second.splitlines()[2:]]
    assert rows[1].startswith(f"dreaming {equal} ")  # dreaming against the equal update
    assert rows[2].startswith(f"{equal} no dreaming ")  # the update against no dreaming


def test_a_condition_whose_parts_are_not_all_there_is_left_out_of_the_contrasts(tmp_path, capsys):
    """A condition split into part<k>/ runs of 2000 games each, of which only realizations
    0-3 of 0-9 are there, is not read as the condition:
    stays out of the figure, stats.txt and contrasts.txt with a note until its parts hold
    every realization."""
    p = panels.get_panel("fig4a")
    equal = "no dreaming, 1 equal update"
    rng = np.random.default_rng(0)
    dirs = condition_dirs(p, tmp_path)
    for label in ("no dreaming", "dreaming"):
        cfg = condition_config(p, label, games=200, preset="debug")
        write_done(dirs[label], cfg, -1.0 + 0.1 * rng.standard_normal((10, 200)))
    whole = condition_config(p, equal, games=200, preset="debug")

    def part(k: int) -> None:
        cfg = whole.model_copy(update={"realization_offset": k, "realizations": 2})
        write_done(dirs[equal] / f"part{k}", cfg, 0.1 * rng.standard_normal((2, 200)))

    part(0), part(2)
    experiments.redraw(p, tmp_path, quiet=True)
    text = (tmp_path / "contrasts.txt").read_text()
    assert f"left out: {equal}" in text and "secondary" not in text
    assert f"{equal}: its parts hold 4 of realizations 0..9" in capsys.readouterr().err
    stats_txt = (tmp_path / "stats.txt").read_text()  # a piece is not read as the whole
    assert f"\n{equal} " not in stats_txt and "left out, not all of its parts" in stats_txt
    for k in (4, 6, 8):
        part(k)
    experiments.redraw(p, tmp_path, quiet=True)
    text = (tmp_path / "contrasts.txt").read_text()
    assert "left out" not in text and f"dreaming {equal} " in " ".join(text.split())


def test_a_figure_of_nothing_but_missing_parts_is_a_one_line_error(tmp_path, capsys):
    p = panels.select_conditions([panels.get_panel("fig4a")], only=["no dreaming"])[0]
    cfg = condition_config(p, "no dreaming", games=20, preset="debug")
    piece = cfg.model_copy(update={"realizations": 2})
    write_done(condition_dirs(p, tmp_path)["no dreaming"] / "part0", piece, np.zeros((2, 20)))
    with pytest.raises(ExperimentError, match="split into parts of which some are missing"):
        experiments.redraw(p, tmp_path, quiet=True)
    assert not (tmp_path / "stats.txt").exists()


def test_the_confirmation_panel_is_the_pre_registered_protocol():
    p = panels.confirmation(
        ("reward baseline", ["phases.n_dreams=1", "phases.dream_baseline=0.99"], 1)
    )
    assert p.realizations == 30 and p.games == 2000 and not p.paper
    cfgs = {label: condition_config(p, label) for label in p.conditions}
    assert all(c.realization_offset == 100 for c in cfgs.values())  # never screened (0-9)
    a, b, variant = cfgs.values()  # the controls first
    assert variant.phases.dream_baseline == 0.99 and variant.phases.n_dreams == 1
    assert a.phases.n_dreams == 0 and a.phases.n_fut == 0 and a.phases.replay_updates == 0
    assert b.phases.n_dreams == 0 and b.phases.replay_updates == 1 and not b.agent.dream_adam
    la, lb, lv = p.conditions
    assert p.extra["control"] == [(lv, la), (lv, lb)] and p.extra["threshold"] == -0.5
    # dreams on their own Adam state: the replays take it too
    own = panels.confirmation(("4 dreams", ["phases.n_dreams=4", "agent.dream_adam=true"], 4))
    b4 = condition_config(own, list(own.conditions)[1])
    assert b4.agent.dream_adam and b4.phases.replay_updates == 4
    with pytest.raises(ValueError, match="no variant"):
        panels.confirmation()


def test_two_confirmed_variants_share_control_a_and_each_has_its_own_control_b():
    p = panels.confirmation(("x", ["phases.n_dreams=2"], 2), ("y", ["phases.n_dreams=1"], 2))
    a, bx, x, by, y = p.conditions  # (a) once, then each variant after its own (b)
    assert by == "(b) 2 equal updates, as y" and bx == "(b) 2 equal updates"
    assert p.extra["control"] == [(x, a), (x, bx), (y, a), (y, by)]
    assert condition_config(p, by).phases.replay_updates == 2
    assert "x and y" in p.title


def test_the_registered_confirmation_is_the_selection():
    """docs/dreams-that-pay.md: the two variants with the largest screening shift (10 short
    dreams of 5, +0.37; reward baseline, +0.21), each against (a) and its equal updates."""
    p = panels.get_panel("dream-confirm")
    cfg = {label: condition_config(p, label) for label in p.conditions}
    a, b10, v, b1, rb = cfg.values()
    assert list(p.conditions) == [
        "(a) no model use", "(b) 10 equal updates", "10 short dreams of 5",
        "(b) 1 equal update", "reward baseline",
    ]  # fmt: skip
    assert v.phases.dream_branch == 10 and v.phases.T_branch == 5 and v.phases.n_dreams == 0
    assert b10.phases.replay_updates == 10 and b1.phases.replay_updates == 1
    # each (b) is (a) plus its replays and nothing of its variant
    for b, n in ((b10, 10), (b1, 1)):
        assert scheduling.config_differences(a, b) == [f"phases.replay_updates: 0 -> {n}"]
    assert rb.phases.n_dreams == 1 and rb.phases.dream_baseline == 0.99
    assert a.phases.n_dreams == 0 and a.phases.replay_updates == 0 and a.phases.dream_branch == 0
    assert all(c.realization_offset == 100 and c.games == 2000 for c in cfg.values())
    assert not p.paper  # `reproduce all` leaves it out


def test_fig2d_with_a_variant_learns_only_in_the_variants_dreams():
    v = "10 short dreams of 5"
    p = panels.dream_only(v, PANELS["dream-variants"].conditions[v])
    base, variant = (condition_config(p, label) for label in p.conditions)
    assert not base.agent.learn_awake and base.phases.n_dreams == 1  # the fig2d condition
    assert (
        condition_config(panels.get_panel("fig2d"), next(iter(PANELS["fig2d"].conditions))) == base
    )
    assert not variant.agent.learn_awake and variant.phases.dream_branch == 10
    assert variant.phases.n_dreams == 0 and p.realizations == 10 and p.games == 2000
    assert p.extra["control"] == "dreaming, no awake policy gradient" and not p.paper


def test_the_readouts_study_pairs_each_arm_with_itself_without_dreaming():
    pairs = panels.get_panel("dream-readouts").extra["control"]
    assert ("fixed W, dreaming", "fixed W, no dreaming") in pairs
    assert all(c == k.replace("dreaming", "no dreaming") for k, c in pairs) and len(pairs) == 4


def test_the_confirmation_is_tested_against_both_controls(tmp_path):
    p = panels.confirmation(("reward baseline", ["phases.dream_baseline=0.99"], 1))
    rng = np.random.default_rng(0)
    for i, (label, d) in enumerate(condition_dirs(p, tmp_path).items()):
        rewards = -1.0 + 0.3 * (i == 2) + 0.1 * rng.standard_normal((30, 100))
        write_done(d, condition_config(p, label, games=100), rewards)
    experiments.redraw(p, tmp_path, quiet=True)  # a Panel, not only a registered name
    text = (tmp_path / "contrasts.txt").read_text()
    assert "Holm over 2 contrasts" in text and "(a) no model use" in text
    assert "(b) 1 equal update" in text and (tmp_path / "dream-confirm.png").exists()


def test_reproduce_seed_and_dtype_reach_the_config_typed():
    """`reproduce --seed/--dtype` arrive as typed updates, applied before a condition's own
    sets: no panel's condition may set them, or it would beat the flag."""
    p = PANELS["fig2c"]
    label = next(iter(p.conditions))
    cfg = condition_config(p, label, updates={"seed": 7, "dtype": "float64"})
    assert (cfg.seed, cfg.dtype) == (7, "float64")
    assert condition_config(p, label).seed != 7
    for panel in PANELS.values():
        for sets in panel.conditions.values():
            assert not any(s.split("=")[0] in ("seed", "dtype") for s in sets), panel.name


def test_status_counts_the_realizations_no_part_holds_yet(tmp_path):
    """`reproduce --status` of a condition split into parts: a row for the realizations no
    part holds yet, at the started parts' CPU pace per realization-game."""
    import torch
    from safetensors.torch import save_file

    from biodream.experiments.runner import panel_status

    panel = PANELS["fig3d"]
    label, cond = next(iter(condition_dirs(panel, tmp_path).items()))
    cfg = condition_config(panel, label)  # 10 realizations x 2000 games
    (piece, d), *_ = condition_tasks(cfg, cond, n_parts=5)  # part0: realizations 0-1
    d.mkdir(parents=True)
    (d / "config.json").write_text(piece.to_json())
    (d / "checkpoint").mkdir()
    save_file({"none": torch.zeros(1)}, str(d / "checkpoint" / "state.safetensors"),
              {"games_done": "100"})  # fmt: skip
    # 1 CPU s per game for 2 realizations: 0.5 s per realization-game
    blocks = [[0, 50, 50.0, 50.0], [50, 50, 50.0, 50.0]]
    (d / "timing.json").write_text(json.dumps({"seconds": 100.0, "blocks": blocks}))
    rows = [r for r in panel_status(panel, tmp_path) if r["condition"].startswith(label)]
    assert [r["condition"] for r in rows] == [
        f"{label} (part0)",
        f"{label} (realizations 2-9: 8 in no part yet)",
    ]
    assert rows[0]["left"] == 1900.0  # its own 1900 games at 1 s
    assert rows[1]["state"] == "not started" and rows[1]["left"] == 0.5 * 8 * 2000
    # every realization held: no such row
    for c, dd in condition_tasks(cfg, cond, n_parts=5)[1:]:
        write_done(dd, c, np.zeros((c.realizations, 2000)))
    rows = [r for r in panel_status(panel, tmp_path) if r["condition"].startswith(label)]
    assert len(rows) == 5 and not any("no part yet" in r["condition"] for r in rows)


def test_status_shows_the_parts_recorded_in_recorded(tmp_path):
    """`reproduce --status --recorded DIR`: the parts committed in DIR that --out lacks are
    rows of their own (`recorded` where reproduce --recorded takes them as done, `data only`
    without a believed DONE), their realizations count as held, and a part --out has is
    shown once, from --out."""
    from biodream.experiments.runner import format_status, panel_status

    panel = PANELS["fig3d"]
    out, rec = tmp_path / "out", tmp_path / "rec"
    label, cond = next(iter(condition_dirs(panel, out).items()))
    record = condition_dirs(panel, rec)[label]
    cfg = condition_config(panel, label)  # 10 realizations x 2000 games
    tasks = condition_tasks(cfg, cond, n_parts=5)
    (c0, d0), (c1, d1), (c2, d2) = tasks[:3]
    d0.mkdir(parents=True)
    (d0 / "config.json").write_text(c0.to_json())  # part0 here: started, nothing done
    for c, d in ((c0, d0), (c1, d1), (c2, d2)):  # part0, part2, part4 committed there
        r = record / d.name
        write_done(r, c, np.zeros((c.realizations, c.games)))
        if d == d1:
            (r / "DONE").write_text(done_record(r))  # believed: the checksums hold
        for extra in ("checkpoint", "weights.safetensors"):  # a record holds no weights
            p = r / extra
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    rows = [r for r in panel_status(panel, out, rec) if r["condition"].startswith(label)]
    assert [(r["condition"], r["state"]) for r in rows] == [
        (f"{label} (part0)", "stopped"),
        (f"{label} (part2)", "recorded"),
        (f"{label} (part4)", "data only"),
        (f"{label} (realizations 6-9: 4 in no part yet)", "not started"),
    ]
    assert rows[1]["run"] == record / d1.name and rows[1]["left"] == 0.0
    assert "recorded: a finished run's committed record" in format_status(
        panel, out, panel_status(panel, out, rec)
    )
    # without --recorded only --out's part is seen
    rows = [r for r in panel_status(panel, out) if r["condition"].startswith(label)]
    assert [r["condition"] for r in rows] == [
        f"{label} (part0)",
        f"{label} (realizations 2-9: 8 in no part yet)",
    ]


def test_stats_txt_notes_a_run_smaller_than_its_protocol(tmp_path):
    """`biodream figure` on a -B 2 --games 100 run of fig2c says in stats.txt that it is
    not the protocol's 10 x 2000; a run as large as it was asked for has no such note."""
    p = panels.get_panel("fig2c")
    configs = {k: condition_config(p, k, realizations=2, games=100) for k in p.conditions}
    for label, d in condition_dirs(p, tmp_path).items():
        write_done(d, configs[label], np.zeros((2, 100)))
    experiments.redraw(p, tmp_path, quiet=True)
    text = (tmp_path / "stats.txt").read_text()
    assert "fewer realizations x games than the protocol" in text
    assert all(f"{k}: 2 x 100 of 10 x 2000" in text for k in p.conditions)
    experiments.redraw(p, tmp_path, quiet=True, configs=configs)  # as `reproduce -B 2` draws it
    assert "fewer realizations" not in (tmp_path / "stats.txt").read_text()


def test_panel_options_are_typed_and_checked():
    p = panels.get_panel("fig2c")
    assert isinstance(p.extra, panels.PanelOptions) and p.extra.ylim == (-2.0, 1.0)
    # the mapping forms the committed report scripts use still read the same values
    s = panels.get_panel("dream-variants")
    assert s.extra["control"] == s.extra.control and s.extra.get("first_game", 1) == 50
    assert "from_run" not in s.extra and s.extra.get("grid", "none") == "none"
    with pytest.raises(KeyError):
        s.extra["grid"]
    # a mapping given to Panel is checked: an unknown option is a one-line error
    base = {k: v for k, v in p.__dict__.items() if k != "extra"}
    ok = Panel(**{**base, "extra": {"control": "dreaming", "first_game": 50}})
    assert ok.extra.control == "dreaming"
    with pytest.raises(panels.ExperimentError, match="unknown panel option 'controls'"):
        Panel(**{**base, "extra": {"controls": "dreaming"}})

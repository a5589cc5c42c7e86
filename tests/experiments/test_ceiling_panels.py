"""Issue 25's panels: the ceiling screening (four ceiling conditions, (a), (b)) and the
learner sweep (agent Adam lr x replay updates), at tiny size and on synthetic runs."""

from __future__ import annotations

import csv

import numpy as np
import torch
from synthetic import write_done

from biodream.experiments import curve_stats as stats
from biodream.experiments import registry as panels
from biodream.experiments import runner as experiments
from biodream.experiments import scheduling, studies
from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.registry import PANELS
from biodream.experiments.runner import run_panel


def _cfgs(name: str):
    p = PANELS[name]
    return {label: condition_config(p, label) for label in p.conditions}


def test_the_ceiling_screening_is_the_issues_protocol():
    p = PANELS["ceiling-screening"]
    assert p.games == 1000 and p.realizations == 10 and p.world == "pong-ram" and not p.paper
    cfg = _cfgs("ceiling-screening")
    a, b, ref = cfg["(a) no model use"], cfg["(b) 10 equal updates"], cfg["10 short dreams of 5"]
    assert all(c.preset == "authors" and c.realization_offset == 0 for c in cfg.values())
    assert scheduling.config_differences(a, b) == ["phases.replay_updates: 0 -> 10"]
    assert ref.phases.dream_branch == 10 and ref.phases.T_branch == 5 and ref.phases.n_dreams == 0
    assert ref == condition_config(PANELS["dream-variants"], "10 short dreams of 5")
    seen = set()
    for label, c in cfg.items():
        if not label.startswith("ceiling"):
            continue
        diff = scheduling.config_differences(ref, c)  # each changes only what it names
        dyn, rew = c.phases.branch_dynamics, c.phases.branch_reward
        assert ("emulator dynamics" in label) == (dyn == "emulator"), label
        assert ("true reward" in label) == (rew == "emulator"), label
        assert len(diff) == (dyn == "emulator") + (rew == "emulator"), diff
        seen.add((dyn, rew))
    assert seen | {("model", "model")} == {
        (d, r) for d in ("model", "emulator") for r in ("model", "emulator")
    }
    pairs = p.extra["control"]
    assert all((c, "(a) no model use") in pairs for c in list(p.conditions)[1:])
    assert all((c, "10 short dreams of 5") in pairs for c in p.conditions if "ceiling" in c)


def test_the_ceiling_screening_runs(tmp_path):
    """Every condition trains at tiny size (debug, 1 realization x 3 games), is drawn and
    gets its stats row; the ceiling runs count their emulator steps, the others do not."""
    p = PANELS["ceiling-screening"]
    run_panel(p, tmp_path, realizations=1, games=3, preset="debug", progress=False)
    start = condition_config(p, "(a) no model use", preset="debug").agent.start_learn
    for label, d in condition_dirs(p, tmp_path).items():
        assert (d / "DONE").exists(), label
        with open(d / "metrics.csv") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 3
        if label.startswith("ceiling"):
            sims = [r["dream_sim_steps"] for r in rows]
            assert all(s == "" for s in sims[:start]) and all(s == "50" for s in sims[start:])
        else:
            assert "dream_sim_steps" not in rows[0], label
    with open(tmp_path / "stats.csv", newline="") as f:
        assert [r["condition"] for r in csv.DictReader(f)] == list(p.conditions)


def test_the_learner_sweep_is_the_grid():
    p = PANELS["learner-sweep"]
    cfg = _cfgs("learner-sweep")
    assert len(cfg) == 16 and p.games == 1000 and p.realizations == 10 and p.plot == "sweep"
    base = cfg["lr x1, 0 replays"]
    a = condition_config(PANELS["ceiling-screening"], "(a) no model use")
    assert scheduling.config_differences(a, base) == ["model.freeze_after: None -> 0"]
    for label, (f, n) in p.extra["grid"].items():
        c = cfg[label]
        assert c.phases.n_dreams == 0 and c.phases.dream_branch == 0 and c.phases.n_fut == 0
        assert c.phases.replay_updates == n
        assert c.agent.lr_W == f * base.agent.lr_W and c.agent.lr_R_pi == f * base.agent.lr_R_pi
        assert c.model == base.model and c.agent.alpha_rout == base.agent.alpha_rout
        assert c.model.freeze_after == 0  # the model no cell reads does not learn
    assert sorted({tuple(v) for v in p.extra["grid"].values()}) == sorted(
        (f, n) for f in panels.LR_FACTORS for n in panels.REPLAYS
    )


def test_the_learner_sweep_figure_is_the_grid_of_aucs(tmp_path):
    """Synthetic runs whose AUC is known per cell (reward = -1 + 0.1 row + 0.02 column):
    the grid figure and the contrasts against lr x1, 0 replays are written."""
    p = PANELS["learner-sweep"]
    rng = np.random.default_rng(0)
    rows = sorted({v[0] for v in p.extra["grid"].values()})
    cols = sorted({v[1] for v in p.extra["grid"].values()})
    for label, d in condition_dirs(p, tmp_path).items():
        f, n = p.extra["grid"][label]
        level = -1.0 + 0.1 * rows.index(f) + 0.02 * cols.index(n)
        rewards = level + 0.01 * rng.standard_normal((10, 200))
        write_done(d, condition_config(p, label, games=200), rewards)
    experiments.redraw("learner-sweep", tmp_path, quiet=True)
    assert (tmp_path / "learner-sweep-grid.png").stat().st_size > 0
    assert (tmp_path / "learner-sweep.png").stat().st_size > 0
    text = (tmp_path / "contrasts.txt").read_text()
    assert "Holm over 15 contrasts" in text
    best = max(
        condition_dirs(p, tmp_path).items(), key=lambda kv: stats.auc(stats.load_metrics(kv[1]),
                                                                      first_game=50).mean()
    )[0]  # fmt: skip
    assert best == "lr x4, 10 replays"


def test_the_learner_sweep_runs_at_tiny_size(tmp_path):
    one = panels.select_conditions(
        [PANELS["learner-sweep"]], only=["lr x0.5, 1 replays", "lr x4, 0 replays"]
    )[0]
    run_panel(one, tmp_path, realizations=1, games=3, preset="debug", progress=False)
    for d in condition_dirs(one, tmp_path).values():
        assert (d / "DONE").exists()
    assert (tmp_path / "learner-sweep-grid.png").exists()


def test_only_takes_labels_with_commas():
    """--only splits at commas; a label with commas of its own is put back together."""
    from biodream.cli import build_parser
    from biodream.experiments.panels import select_conditions
    from biodream.experiments.registry import PANELS

    p = PANELS["ceiling-screening"]
    text = "10 short dreams of 5,ceiling: emulator dynamics, true reward"
    only = build_parser().parse_args(["reproduce", p.name, "--only", text]).only
    (kept,) = select_conditions([p], only)
    assert list(kept.conditions) == [
        "10 short dreams of 5",
        "ceiling: emulator dynamics, true reward",
    ]


def test_a_learner_without_model_use_is_the_same_with_its_model_frozen(tmp_path):
    """The sweep freezes the world model that nothing in it reads (``model.freeze_after=0``):
    the agent's numbers (reward, entropy, rates) and its weights are those of the same run
    whose model learns, lr and replay updates changed as in a sweep cell; the model's own
    error columns are the only ones that change."""
    from safetensors.torch import load_file

    from biodream.core.config import resolve
    from biodream.run.training import train

    sets = studies._learner(2.0, 1)
    runs = {}
    for name, extra in (("frozen", []), ("learning", ["model.freeze_after=null"])):
        small = ["agent.start_learn=1", "agent.N=60", "model.N=60"]
        cfg = resolve("authors", [*sets, *extra, *small], world="pong-ram", realizations=2, games=3)
        runs[name] = train(cfg, tmp_path / name, progress=False)
    assert resolve("authors", sets).model.freeze_after == 0
    rows = {k: list(csv.DictReader(open(d / "metrics.csv"))) for k, d in runs.items()}
    for col in ("reward", "entropy", "agent_rate", "steps", "interactions"):
        assert [r[col] for r in rows["frozen"]] == [r[col] for r in rows["learning"]], col
    assert [r["model_xi_error"] for r in rows["frozen"]] != [
        r["model_xi_error"] for r in rows["learning"]
    ]  # the model did learn in one of them: the check can fail
    w = {k: load_file(str(d / "weights.safetensors")) for k, d in runs.items()}
    agent = [k for k in w["frozen"] if k.startswith("agent.")]
    assert agent and all(torch.equal(w["frozen"][k], w["learning"][k]) for k in agent)
    assert not torch.equal(w["frozen"]["model.W"], w["learning"]["model.W"])

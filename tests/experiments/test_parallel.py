"""Sweeps over a parameter grid, and the Ray backend: the same run directories, the same
numbers as the local one."""

from __future__ import annotations

import csv
import json
import sys

import pytest
import torch
from conftest import biodream, biodream_here, one_line

from biodream import cli
from biodream.experiments import curve_stats as stats
from biodream.experiments import parallel
from biodream.experiments.sweep import GridPoint, grid_points, parse_grid

TINY = ["--preset", "debug", "--games", "3", "-B", "2", "--no-progress"]


@pytest.fixture(autouse=True, scope="module")
def _keep_torch_threads():
    """``cli.main`` sets one torch thread (as the script does); give the others back."""
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


# --------------------------------------------------------------------------- the grid


def test_grid_is_the_cartesian_product_in_order():
    grid = parse_grid(["model.lr_W=0.002,0.004", "agent.c_y=3,5,7", "record=[0,1],[2]"])
    assert grid["record"] == ["[0,1]", "[2]"]  # commas inside brackets do not split
    points = grid_points(grid)
    assert len(points) == 2 * 3 * 2
    assert points[0].name == "model.lr_W=0.002__agent.c_y=3__record=-0-1-"
    assert points[1].overrides == ["model.lr_W=0.002", "agent.c_y=3", "record=[2]"]
    assert len({p.name for p in points}) == len(points)
    assert GridPoint((("world_options.encoder", "/a/b"),)).name == "world_options.encoder=-a-b"


def test_tiny_sweep_trains_each_point_and_skips_it_after(tmp_path, capsys):
    out = tmp_path / "sweep"
    sweep = ["sweep", *TINY, "--world", "toy-bandit", "--jobs", "1", "--out", str(out)]
    sweep += ["--grid", "agent.c_y=1,5", "--grid", "seed=0,1"]
    assert cli.main([*sweep, "--set", "model.lr_W=0.002"]) == 0
    printed = capsys.readouterr().out
    points = {
        "agent.c_y=1__seed=0": (1, 0),
        "agent.c_y=1__seed=1": (1, 1),
        "agent.c_y=5__seed=0": (5, 0),
        "agent.c_y=5__seed=1": (5, 1),
    }
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == list(points)
    for name, (c_y, seed) in points.items():
        cfg = json.loads((out / name / "config.json").read_text())
        assert (cfg["agent"]["c_y"], cfg["seed"]) == (c_y, seed)
        assert cfg["model"]["lr_W"] == 0.002 and cfg["world"] == "toy-bandit"
        assert (out / name / "DONE").exists()
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(int(r["agent.c_y"]), int(r["seed"])) for r in rows] == list(points.values())
    for r, name in zip(rows, points, strict=True):
        m = stats.load_metrics(out / name)
        assert float(r["final_mean"]) == pytest.approx(m.reward.mean())
        assert (r["realizations"], r["games"]) == ("2", "3")
    assert float(rows[0]["final_mean"]) > 0  # toy-bandit pays: the table is not all zeros
    assert "agent.c_y" in printed and "final reward" in printed

    def stamps():
        return {n: (out / n / "metrics.csv").stat().st_mtime_ns for n in points}

    before = stamps()
    assert cli.main([*sweep, "--set", "model.lr_W=0.002"]) == 0  # again: nothing to train
    assert stamps() == before
    # a point whose directory holds another config is refused, nothing is touched
    line = one_line(biodream_here(*sweep, "--set", "model.lr_W=0.003"))
    assert "another config" in line and "model.lr_W" in line
    assert stamps() == before


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--grid", "model.nonsense=1,2"], "unknown parameter"),
        (["--grid", "agent.c_y=1,,2"], "empty value"),
        (["--grid", "agent.c_y=1,1"], "repeated"),
        (["--grid", "agent.c_y"], "key=v1,v2"),
        (["--grid", "agent.c_y=1", "--grid", "agent.c_y=2"], "twice"),
        (["--grid", "agent.c_y=1,2", "--set", "agent.c_y=3"], "both"),
        (["--grid", "agent.N=8,-1"], "agent.N"),
        (["--grid", "agent.c_y=1", "--world", "tetris"], "unknown world"),
        (["--grid", "agent.c_y=1", "--address", "auto"], "--backend ray"),
        (["--grid", "agent.c_y=1", "--backend", "spark"], "backend"),
        ([], "--grid"),
    ],
)
def test_bad_sweep_is_one_line_exit_2(tmp_path, args, needle):
    out = tmp_path / "sweep"
    assert needle in one_line(biodream_here("sweep", *TINY, "--out", str(out), *args))
    assert not out.exists()


def test_without_ray_the_error_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    args = ["reproduce", "fig2c", *TINY, "--backend", "ray", "--out", str(tmp_path / "x")]
    line = one_line(biodream_here(*args))
    assert "Ray is not installed: pip install 'biodream[ray]'" in line
    with pytest.raises(parallel.TaskError, match="Ray is not installed"):
        parallel.run_tasks([], backend="ray")


def test_unknown_backend():
    with pytest.raises(parallel.TaskError, match="unknown backend"):
        parallel.run_tasks([], backend="spark")


# --------------------------------------------------------------------------- Ray


def test_ray_backend_gives_the_local_numbers(tmp_path):
    pytest.importorskip("ray")
    common = ["reproduce", "fig2c", "--preset", "debug", "--games", "2", "-B", "2"]
    common += ["--jobs", "2", "--no-progress"]
    ray_run = biodream(*common, "--backend", "ray", "--out", "ray", cwd=tmp_path)
    assert ray_run.returncode == 0, ray_run.stderr[-3000:]
    local = biodream(*common, "--backend", "local", "--out", "local", cwd=tmp_path)
    assert local.returncode == 0, local.stderr[-3000:]
    for cond in ("no-dreaming", "dreaming"):
        a, b = tmp_path / "ray" / cond, tmp_path / "local" / cond
        assert (a / "DONE").exists()
        assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes(), cond
        assert (a / "weights.safetensors").read_bytes() == (b / "weights.safetensors").read_bytes()
    stats_csv = [(tmp_path / d / "stats.csv").read_text() for d in ("ray", "local")]
    assert stats_csv[0] == stats_csv[1]
    assert (tmp_path / "ray" / "fig2c.png").exists()
    # `figure` reads what the Ray tasks wrote like any other run
    fig = biodream("figure", "fig2c", "ray", cwd=tmp_path)
    assert fig.returncode == 0, fig.stderr[-3000:]


def test_ray_sweep_reports_the_failing_point_in_one_line(tmp_path):
    """A task that fails on a Ray worker: one line naming its directory and the cause."""
    pytest.importorskip("ray")
    p = biodream(
        "sweep", *TINY, "--world", "toy-bandit", "--backend", "ray", "--jobs", "2",
        "--grid", "world_options.rewarded=1,7", "--out", str(tmp_path / "s"),
    )  # fmt: skip
    assert p.returncode == 2, p.stderr[-3000:]
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("biodream: error")]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert "world_options.rewarded=7" in lines[0] and "rewarded" in lines[0].split("failed:")[1]


def test_each_run_is_reported_as_it_finishes_not_at_the_pools_end(tmp_path):
    """``run_tasks(on_done=)`` (what ``reproduce --recorded`` records with) hears of a short
    run while a long one beside it still trains: a pool that reported only at its end would
    show the long run finished at the first report."""
    from biodream.core.config import resolve
    from biodream.run.directory import run_finished

    short = resolve("debug", world="toy-bandit", realizations=1, games=1)
    long = resolve("debug", world="toy-bandit", realizations=1, games=400)
    d_short, d_long = tmp_path / "short", tmp_path / "long"
    heard: list[tuple[str, bool]] = []
    parallel.run_tasks(
        [(long, d_long), (short, d_short)], jobs=2, progress=False,
        on_done=lambda d: heard.append((d.name, run_finished(d_long))),
    )  # fmt: skip
    assert [name for name, _ in heard] == ["short", "long"]
    assert heard[0] == ("short", False)  # the long run was still training
    assert run_finished(d_short) and run_finished(d_long)

"""What a new user meets first: the Python API page (docs/api.md), --version / --json /
python -m biodream, and the small faults met there (status of committed data, compare
--against, dream --from-step, diagnose's warning, list's width, the reward.png legend, the
encoder's default folder, packaging)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import biodream, biodream_here, one_line

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("new_user") / "run"
    p = biodream("train", "--preset", "debug", "--no-progress", "-B", "2", "--games", "4",
                 "--out", str(out))  # fmt: skip
    assert p.returncode == 0, p.stderr
    return out


def test_the_api_page_example_runs_as_written(tmp_path):
    text = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=env)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert "pong-ram (2, 6) True" in p.stdout and "(210, 160, 3)" in p.stdout
    assert (tmp_path / "runs" / "notebook" / "reward.png").exists()


def test_import_biodream_exports_the_api_lazily():
    code = (
        "import sys, biodream\n"
        "assert 'biodream.run.training' not in sys.modules and 'torch' not in sys.modules\n"
        "print(sorted(n for n in biodream.__all__))\n"
        "print(biodream.train.__module__, biodream.resolve.__module__)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    for name in ("Config", "resolve", "train", "load_run", "load_metrics", "plot_run", "DreamEnv"):
        assert repr(name) in p.stdout
    assert "biodream.api biodream.core.config" in p.stdout


def test_version_and_python_m_biodream():
    from biodream import __version__

    p = subprocess.run([sys.executable, "-m", "biodream", "--version"], capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0 and p.stdout.strip() == f"biodream {__version__}"
    assert biodream("--version").stdout.strip() == p.stdout.strip()
    p = subprocess.run([sys.executable, "-m", "biodream", "worlds"], capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert p.returncode == 0 and "pong-ram" in p.stdout
    bad = subprocess.run([sys.executable, "-m", "biodream", "nonsense"], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert "invalid choice" in one_line(bad)


def test_list_fits_100_columns_and_has_json():
    p = biodream("list")
    assert p.returncode == 0
    assert max(len(line) for line in p.stdout.splitlines()) <= 100
    data = json.loads(biodream("list", "--json").stdout)
    fig2c = next(d for d in data if d["panel"] == "fig2c")
    assert fig2c["realizations"] == 10 and "dreaming" in fig2c["conditions"]


def test_status_of_committed_data_is_data_only_not_stopped():
    out = ROOT / "docs" / "results" / "dream-readouts"
    p = biodream("reproduce", "dream-readouts", "--out", str(out), "--status")
    assert p.returncode == 0, p.stderr
    line = next(ln for ln in p.stdout.splitlines() if "population code, fixed W, dreaming" in ln)
    assert "data only" in line and "1000/1000" in line and line.endswith("0.0 h")
    assert "stopped" not in p.stdout
    data = json.loads(biodream("reproduce", "dream-readouts", "--out", str(out), "--status",
                               "--json").stdout)  # fmt: skip
    rows = {r["condition"]: r for r in data["dream-readouts"]}
    assert rows["fixed W, dreaming"]["state"] == "data only"
    assert rows["fixed W, dreaming"]["games"] == 1000


def test_compare_against_with_short_runs_is_one_line_before_any_table(tiny):
    p = biodream("compare", f"a={tiny}", f"b={tiny}", "--against", "a")
    assert "--from-game" in one_line(p) and p.stdout == ""
    p = biodream(
        "compare", f"a={tiny}", f"b={tiny}", "--against", "a", "--from-game", "0", "--json"
    )
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)
    assert [r["condition"] for r in data["stats"]["rows"]] == ["a", "b"]
    assert data["contrasts"][0]["control"] == "a" and data["contrasts"][0]["shift_mean"] == 0


def test_stats_json(tiny):
    p = biodream("stats", str(tiny), "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout) == json.loads((tiny / "cost.json").read_text())


def test_dream_from_step_out_of_range_fails_before_playing(tiny):
    assert "--from-step 500" in one_line(biodream_here("dream", str(tiny), "--from-step", "500"))
    assert not (tiny / "dream").exists()  # nothing played, nothing written


def test_diagnose_leaks_no_runtime_warning(tiny):
    """-W error turns any RuntimeWarning into an exception (a traceback, exit 1)."""
    p = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", "biodream", "diagnose", str(tiny),
         "--games", "2", "--horizon", "4", "--plans", "1,2", "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Warning" not in p.stderr


def test_reward_plot_legend_names_the_mean_and_the_percentile():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from biodream.experiments.figures import reward_curve

    fig, ax = plt.subplots()
    reward_curve(ax, np.arange(4.0), np.random.default_rng(0).normal(size=(3, 4)), "C0", "run")
    handles, labels = ax.get_legend_handles_labels()
    plt.close(fig)
    styles = dict(zip(labels, (h.get_linestyle() for h in handles), strict=True))
    assert styles == {"run: mean": "--", "run: 80th pct": "-"}


def test_encoder_train_saves_where_the_world_looks(tmp_path):
    env = dict(os.environ, BIODREAM_CACHE=str(tmp_path / "cache"), PYTHONWARNINGS="ignore")
    args = ["encoder", "train", "--frames", "40", "--epochs", "1", "--patience", "1"]
    p = subprocess.run([sys.executable, "-m", "biodream", *args], capture_output=True,
                       text=True, timeout=300, env=env)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "cache" / "encoders" / "boxing-conv" / "encoder.json").is_file()
    p = subprocess.run([sys.executable, "-m", "biodream", "train", "--world", "boxing-pixels",
                        "--preset", "debug", "--games", "1", "--no-progress", "--out",
                        str(tmp_path / "bx")], capture_output=True, text=True, timeout=300,
                       env=env)  # fmt: skip
    assert p.returncode == 0, p.stderr  # no world_options.encoder needed


def test_license_citation_and_project_urls():
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in cff and "title: biodream" in cff
    assert "Towards biologically plausible Dreaming and Planning" in cff
    py = (ROOT / "pyproject.toml").read_text()
    assert "[project.urls]" in py and "classifiers" in py and 'license-files = ["LICENSE"]' in py


def test_a_refused_command_line_imports_no_torch(tmp_path):
    """A wrong world, panel, condition or folder is refused before torch is imported (half
    a second, not the three or more seconds of loading torch): one process runs each
    refusal through ``biodream.cli.main`` and checks ``sys.modules`` after it."""
    refusals = [
        ["train", "--world", "tetris", "--out", str(tmp_path / "t")],
        ["reproduce", "fig9z"],
        ["reproduce", "fig2c", "--only", "nosuch"],
        ["figure", "fig9z", str(tmp_path)],
        ["figure", "fig2c", str(tmp_path / "none")],
        ["dream", str(tmp_path / "none")],
    ]
    code = (
        "import sys, json\n"
        "from biodream import cli\n"
        f"for argv in json.loads({json.dumps(json.dumps(refusals))}):\n"
        "    assert cli.main(argv) == 2, argv\n"
        "    assert 'torch' not in sys.modules, argv\n"
        "print('ok')\n"
    )
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, env=env)  # fmt: skip
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-2000:]

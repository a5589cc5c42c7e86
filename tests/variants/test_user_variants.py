"""A variant from the user's own file (examples/my_variant.py): registered by name, run from
Python and from the command line, its state in the checkpoint, without editing biodream."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ENV, biodream, biodream_here, one_line
from safetensors import safe_open

import biodream as bd
from biodream import variants
from biodream.core.config import ConfigError

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my_variant.py"
TINY = ["--preset", "debug", "-B", "2", "--games", "4", "--no-progress",
        "--set", "phases.n_dreams=1", "--set", "agent.start_learn=0"]  # fmt: skip


@pytest.fixture(scope="module")
def registered():
    variants.load_plugins(str(EXAMPLE))
    assert "real_baseline" in variants.registered()
    return variants.registered()["real_baseline"]


def _weights(run: Path) -> dict:
    """The last checkpoint's tensors (the networks' and the variants' state)."""
    with safe_open(run / "checkpoint" / "state.safetensors", "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118


def test_a_registered_variant_changes_the_dreams_and_is_checkpointed(tmp_path, registered):
    sets = ["phases.n_dreams=1", "agent.start_learn=0", "phases.T_startup=0"]
    world = {"world": "gym:CartPole-v1", "realizations": 2, "games": 4}  # a reward every step
    base = bd.resolve("debug", sets, **world)
    mine = bd.resolve("debug", [*sets, "variants.real_baseline.decay=0.5"], **world)
    assert mine.variants == {"real_baseline": {"decay": 0.5}}
    a = bd.train(base, tmp_path / "base", progress=False)
    b = bd.train(mine, tmp_path / "mine", progress=False)
    wa, wb = _weights(a.path), _weights(b.path)
    assert "real_baseline.b" in wb and "real_baseline.b" not in wa
    assert bool((wb["real_baseline.b"] > 0).all())  # CartPole pays +1 a step
    changed = [k for k in wa if not bool((wa[k] == wb[k]).all())]
    assert any(k.startswith("agent.") for k in changed), "the variant changed no agent weight"


def test_defaults_and_unknown_names_or_options(registered):
    cfg = bd.resolve("debug", ["variants.real_baseline={}"])
    assert variants.check(cfg) == {"real_baseline": {"decay": 0.9}}
    with pytest.raises(ConfigError, match="unknown option 'decy'"):
        variants.check(bd.resolve("debug", ["variants.real_baseline.decy=0.5"]))
    with pytest.raises(ConfigError, match="'nobody' is not registered.*--plugin"):
        variants.check(bd.resolve("debug", ["variants.nobody={}"]))
    with pytest.raises(ValueError, match="built-in"):
        bd.register_variant("branch", lambda s, o: bd.Variant())


def test_from_the_command_line_with_its_plugin(tmp_path):
    """The user's command line names the file (``--plugin``); the run's config only names
    the variant: a resume without the file is refused in one line."""
    out = tmp_path / "run"
    p = biodream("--plugin", EXAMPLE, "train", *TINY, "--set", "variants.real_baseline.decay=0.5",
                 "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert '"real_baseline"' in (out / "config.json").read_text()
    os.environ.pop(variants.PLUGINS_ENV, None)
    for name in [n for n in variants.registered() if n == "real_baseline"]:
        variants._REGISTRY.pop(name)
    fresh = tmp_path / "fresh"
    line = one_line(biodream_here("train", *TINY, "--set", "variants.real_baseline.decay=0.5",
                                  "--out", fresh))  # fmt: skip
    assert "'real_baseline' is not registered" in line and "--plugin" in line
    assert not fresh.exists()
    (out / "DONE").unlink()  # a run to continue: its config names the variant, not the file
    cfg = (out / "config.json").read_text().replace('"games": 4', '"games": 6')
    (out / "config.json").write_text(cfg)
    line = one_line(biodream_here("train", "--resume", out, "--no-progress"))
    assert "'real_baseline' is not registered" in line


def test_a_sweeps_workers_import_the_plugin(tmp_path):
    """Worker processes get the plugin from the environment ``--plugin`` sets."""
    p = biodream("--plugin", EXAMPLE, "sweep", "--preset", "debug", "-B", "1", "--games", "2",
                 "--no-progress", "-j", "2", "--grid", "variants.real_baseline.decay=0.5,0.8",
                 "--out", tmp_path / "sw")  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    done = sorted(d.name for d in (tmp_path / "sw").iterdir() if (d / "DONE").exists())
    assert len(done) == 2, done


def test_a_plugin_that_cannot_be_imported_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv(variants.PLUGINS_ENV, "")  # --plugin sets it in this process
    broken = tmp_path / "broken.py"
    broken.write_text("import biodream\nraise RuntimeError('my own bug')\n")
    for plugin, words in ((tmp_path / "absent.py", "no such file"), (broken, "my own bug")):
        line = one_line(biodream_here("--plugin", plugin, "train", *TINY, "--out", tmp_path / "o"))
        assert f"plugin {plugin}" in line and words in line
    assert not (tmp_path / "o").exists()


def test_the_example_trains_from_python(tmp_path):
    """The example as a user runs it, in a process of its own."""
    r = subprocess.run([sys.executable, str(EXAMPLE), "--preset", "debug", "--games", "4",
                        "--out", str(tmp_path / "ex")], capture_output=True, text=True,
                       timeout=300, env=ENV)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "with variant real_baseline (decay 0.9)" in r.stdout

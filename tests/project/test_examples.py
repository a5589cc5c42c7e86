"""The example gallery (examples/), each run as a user runs it, at a tiny size."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import biodream

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def example(name: str, *args, timeout: int = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)],
                       capture_output=True, text=True, timeout=timeout, env=env)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    return p


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny Pong-from-RAM run (preset debug) with game 3 recorded."""
    out = tmp_path_factory.mktemp("examples") / "run"
    p = biodream("train", "--preset", "debug", "--no-progress", "-B", "2", "--games", "4",
            "--record", "3", "--out", str(out))  # fmt: skip
    assert p.returncode == 0, p.stderr
    return out


def test_every_example_is_tested_and_says_what_it_shows():
    tested = {"train_and_plot.py", "ppo_in_dream.py", "gym_make_dream.py", "nir_roundtrip.py",
              "boxing.py", "my_variant.py"}  # fmt: skip
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested
    for p in EXAMPLES.glob("*.py"):
        doc = p.read_text().split('"""')[1]
        assert "Shows" in doc and "python examples/" in doc or "biodream" in doc, p.name


def test_train_and_plot_from_python(tmp_path):
    out = tmp_path / "api"
    p = example("train_and_plot.py", "--preset", "debug", "--games", "8", "-B", "2", "--out", out)
    assert "2 realizations x 8 games" in p.stdout and (out / "reward.png").exists()
    rows = (out / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 8
    assert '"code": "population"' in (out / "config.json").read_text()


def test_ppo_in_the_dream_then_the_real_game(trained):
    pytest.importorskip("stable_baselines3")
    p = example("ppo_in_dream.py", trained, "--timesteps", "64", "--n-steps", "32",
                "--eval-games", "2")  # fmt: skip
    assert "real-game reward, PPO from the dream" in p.stdout
    assert "real-game reward, random policy" in p.stdout


def test_gym_make_dream_random_agent_with_frames(trained, tmp_path):
    gif = tmp_path / "d.gif"
    p = example("gym_make_dream.py", trained, "--episodes", "2", "--out", gif)
    assert p.stdout.count("dreamed steps") == 2
    assert "8 rendered frames of shape (210, 160, 3)" in p.stdout  # T_dream of preset debug
    from PIL import Image

    with Image.open(gif) as im:  # (Pillow merges identical consecutive frames)
        assert np.asarray(im.convert("RGB")).std() > 0


def test_nir_export_and_reimport(trained):
    pytest.importorskip("nir")
    pytest.importorskip("snntorch")
    p = example("nir_roundtrip.py", trained, "--game", "3")
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("biodream's rebuild"))
    assert float(line.split(": ")[1].split()[0]) >= 0.99
    assert "snnTorch cannot import the faithful graph" in p.stdout


def test_boxing_run(tmp_path):
    out = tmp_path / "bx"
    example("boxing.py", "--frames", "40", "--epochs", "1", "--games", "2", "--preset", "debug",
            "--out", out)  # fmt: skip
    assert (out / "run" / "DONE").exists()
    assert (out / "run" / "dream" / "dream_strip.png").exists()

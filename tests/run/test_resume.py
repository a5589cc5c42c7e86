"""Runs that survive: kill -9 at any moment, Ctrl-C, NaN weights, and bad input that ends
in one line and exit code 2 without touching what is on disk (damaged or edited files of a
run directory: tests/run/test_untrusted_checkpoints.py).

A run killed and resumed (any number of times) must write exactly the metrics.csv and
weights.safetensors of a run never interrupted: byte for byte, no row missing or twice.
The kills and Ctrl-C are real signals to the ``biodream`` console script; the rest (the
uninterrupted runs, the last resume) calls ``biodream.cli.main`` in this process, which is
what the script runs, to save interpreter start-ups.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
from conftest import BIODREAM, ENV, biodream_here, one_line

from biodream import cli
from biodream.core.config import resolve
from biodream.run.directory import RunDir, read_config
from biodream.run.training import (
    STATE_TENSORS,
    build_run,
    game_rows,
    load_checkpoint,
    play_game,
    save_checkpoint,
    train,
)
from biodream.worlds import WORLDS

B = 2
GAMES = 12
RUN = ["--preset", "debug", "--games", str(GAMES), "-B", str(B), "--checkpoint-every", "3"]
RUN += ["--no-progress"]

VARIANTS = {
    "pong": ["--world", "pong-ram"],
    "pong-dream-plan": ["--world", "pong-ram", "--dreams", "1", "--plan", "1"],
    "toy": ["--world", "toy-bandit"],
    # the compiled Adam passes of the model (W and the readouts) and the sparse inputs
    "compiled": ["--world", "pong-ram", "--set", "model.kernel=compiled"]
    + ["--set", "model.rec_kernel=sparse", "--set", "agent.kernel=sparse"],
}
"""Conditions killed and resumed: (dreams on by default in the debug preset)."""


def _start(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*BIODREAM, "train", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


def _rows(run_dir: Path) -> int:
    """Complete data rows of metrics.csv now (-1: none yet)."""
    try:
        text = (run_dir / "metrics.csv").read_text()
    except FileNotFoundError:
        return -1
    return max(0, text.count("\n") - 1)


def _games_done(run_dir: Path) -> int:
    path = run_dir / "checkpoint" / "state.json"
    return json.loads(path.read_text())["games_done"] if path.exists() else 0


def _wait_for(p: subprocess.Popen, ready, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while p.poll() is None and not ready():
        assert time.monotonic() - t0 < timeout, "the run did not get there in time"
        time.sleep(0.003)


@pytest.fixture(autouse=True, scope="module")
def _keep_torch_threads():
    """``cli.main`` sets one torch thread (as the script does); give the others back."""
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def baselines(tmp_path_factory):
    """Every variant run once without interruption, by ``biodream train`` in this process
    (the same code and one torch thread, as in the script: the same numbers)."""
    root = tmp_path_factory.mktemp("baseline")
    for k, v in VARIANTS.items():
        assert cli.main(["train", *RUN, *v, "--out", str(root / k)]) == 0, k
    return {k: root / k for k in VARIANTS}


# --------------------------------------------------------------------------- kill -9


@pytest.mark.parametrize(
    "variant,kills",
    [
        # 0: right after start (config.json written, no game yet); then after 2 games
        # (no checkpoint yet), 5 games (checkpoint 3), 8 games (checkpoint 6)
        ("pong", [0, 2, 5, 8]),
        ("pong-dream-plan", [5]),
        ("toy", [5]),
        ("compiled", [5]),
    ],
)
def test_killed_and_resumed_run_equals_the_uninterrupted_one(tmp_path, baselines, variant, kills):
    if variant == "toy" and "toy-bandit" not in WORLDS:
        pytest.skip("toy-bandit is not registered in biodream.worlds")
    d = tmp_path / "run"
    seen = []
    for k, games in enumerate(kills):
        args = [*RUN, *VARIANTS[variant], "--out", str(d)] if k == 0 else ["--resume", str(d)]
        p = _start(*args, "--no-progress")
        at_launch = _rows(d)
        # at least one new game after the restart (the resumed run first drops the rows
        # past its checkpoint, then writes them again)
        need = max(games * B, at_launch + B if games else 0)
        if games == 0:
            _wait_for(p, lambda: (d / "config.json").exists())
        else:
            _wait_for(p, lambda n=need: _rows(d) >= n)
        p.send_signal(signal.SIGKILL)
        p.communicate()
        assert p.returncode == -signal.SIGKILL, f"run ended before the kill at {games} games"
        seen.append((_rows(d) // B, _games_done(d)))
    assert cli.main(["train", "--resume", str(d), "--no-progress"]) == 0  # to the end, here
    assert (d / "DONE").exists()
    base = baselines[variant]
    assert (d / "metrics.csv").read_bytes() == (base / "metrics.csv").read_bytes(), seen
    assert (d / "weights.safetensors").read_bytes() == (base / "weights.safetensors").read_bytes()
    assert not list(d.rglob("*.tmp"))


# --------------------------------------------------------------------------- Ctrl-C


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_stops_after_the_game_with_a_checkpoint_and_resumes(tmp_path, baselines, sig):
    """Ctrl-C (SIGINT) and a scheduler's SIGTERM: stop after the game, checkpoint, exit 130."""
    d = tmp_path / "run"
    p = _start(*RUN, *VARIANTS["pong"], "--out", str(d))
    _wait_for(p, lambda: _rows(d) >= 2 * B)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if "interrupted" in ln]
    assert len(lines) == 1 and "--resume" in lines[0] and "Traceback" not in err, err
    done = _games_done(d)
    assert 2 <= done < GAMES  # stopped after the game it was playing, not at the end
    assert _rows(d) == done * B  # the checkpoint covers every row written
    assert not (d / "DONE").exists()
    first = json.loads((d / "timing.json").read_text())
    assert first["games"] == done and first["sessions"] == 1 and first["seconds"] > 0
    assert cli.main(["train", "--resume", str(d), "--no-progress"]) == 0
    base = baselines["pong"]
    assert (d / "metrics.csv").read_bytes() == (base / "metrics.csv").read_bytes()
    assert (d / "weights.safetensors").read_bytes() == (base / "weights.safetensors").read_bytes()
    timing = json.loads((d / "timing.json").read_text())  # the wall time of both sessions
    assert timing["games"] == GAMES and timing["sessions"] == 2 and timing["from_game"] == 0
    assert timing["seconds"] > first["seconds"]
    # the stretches between checkpoints cover games 0..GAMES once, across both sessions
    spans = [(g, n) for g, n, sec, cpu in timing["blocks"]]
    assert sum(n for _, n in spans) == GAMES and spans[0][0] == 0
    assert all(a + n == b for (a, n), (b, _) in zip(spans[:-1], spans[1:], strict=True))
    # wall and CPU seconds of each stretch (this process's CPU: one thread, so not above wall)
    assert all(sec > 0 and 0 < cpu <= sec * 1.05 + 0.05 for *_, sec, cpu in timing["blocks"])
    # which code ran each session: where biodream was imported from, its commit
    assert [c["from_game"] for c in timing["code"]] == [0, done]
    assert all(c["package"].endswith("biodream") and "torch" in c for c in timing["code"])


# --------------------------------------------------------------------------- checkpoints


def _weights(sys_) -> dict[str, torch.Tensor]:
    return {
        f"{m}.{n}": getattr(getattr(sys_, m), n).clone()
        for m, names in STATE_TENSORS.items()
        for n in names
    }


def test_kill_during_a_checkpoint_write_leaves_the_previous_one(tmp_path, monkeypatch):
    cfg = resolve("debug", world="pong-ram", realizations=B, games=4)
    run = RunDir.create(tmp_path / "run", cfg)
    sys_, hooks = build_run(cfg)
    res, dream_ret = play_game(sys_, hooks, 0)
    run.append_metrics(game_rows(cfg, sys_, 0, res, dream_ret))  # the rows it covers
    save_checkpoint(run, sys_, hooks, 1)
    good = _weights(sys_)
    play_game(sys_, hooks, 1)  # the weights move on
    assert any(not torch.equal(good[k], v) for k, v in _weights(sys_).items())

    def crash(src, dst):  # the process dies between writing the temp file and renaming it
        raise OSError("killed")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", crash)
        with pytest.raises(OSError, match="killed"):
            save_checkpoint(run, sys_, hooks, 2)
    assert (run.checkpoint / "state.safetensors.tmp").exists()  # the stray temp file
    fresh, fresh_hooks = build_run(cfg)
    assert load_checkpoint(run, fresh, fresh_hooks) == 1
    for k, v in _weights(fresh).items():
        assert torch.equal(v, good[k]), k
    # the stray temp file does not stop the run from resuming to the end
    train(cfg, run.path, progress=False, resume=True)
    assert run.done and not list(run.path.rglob("*.tmp"))


# --------------------------------------------------------------------------- NaN


def test_diverging_run_stops_with_one_line_and_keeps_its_good_checkpoint(tmp_path):
    d = tmp_path / "run"
    args = ["train", "--preset", "debug", "--games", "8", "-B", str(B), "--start-learn", "3"]
    args += ["--checkpoint-every", "2", "--set", "agent.lr_W=1e38", "--no-progress"]
    line = one_line(biodream_here(*args, "--out", str(d)))
    assert "NaN" in line and "checkpoint" in line
    # the agent starts learning at game 3 and its W overflows there: games 0-2 are kept
    assert _games_done(d) == 2 and _rows(d) == 3 * B
    assert not (d / "DONE").exists() and not (d / "weights.safetensors").exists()
    cfg = read_config(d)
    sys_, hooks = build_run(cfg)
    assert load_checkpoint(RunDir(d, cfg), sys_, hooks) == 2
    assert bool(torch.isfinite(sys_.agent.W).all())


# --------------------------------------------------------------------------- bad input


def test_resume_of_a_directory_that_holds_no_run(tmp_path):
    (tmp_path / "empty").mkdir()
    line = one_line(biodream_here("train", "--resume", str(tmp_path / "empty")))
    assert "not a run directory" in line
    line = one_line(biodream_here("train", "--resume", str(tmp_path / "missing")))
    assert "not a run directory" in line


def test_unknown_panel(tmp_path):
    line = one_line(biodream_here("reproduce", "fig9z", "--out", str(tmp_path / "x")))
    assert "unknown panel" in line and "fig2c" in line
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--world", "boxing-pixels", "--set", "world_options.encoder=/nonexistent"], "encoder"),
        (["--set", "world_options.bogus=1"], "bogus"),
        (["--set", "model.lr_W=inf"], "model.lr_W"),
        (["--set", "model.lr_W=NaN"], "model.lr_W"),
        (["--set", "agent.lr_R_pi=true"], "agent.lr_R_pi"),
        (["--set", "agent.N=true"], "agent.N"),
    ],
)
def test_bad_world_option_or_number_leaves_no_run_behind(tmp_path, args, needle):
    out = tmp_path / "x"
    line = one_line(
        biodream_here("train", "--preset", "debug", "--games", "1", "--out", out, *args)
    )
    assert needle in line
    assert not out.exists()

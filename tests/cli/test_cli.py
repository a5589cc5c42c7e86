"""The `biodream` commands run as a user runs them: a subprocess, a tiny budget. Each
command's smoke test and one refusal go through the console script; further refusals run
the same command lines in the test's process (``biodream_here``)."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import biodream, biodream_here, one_line

from biodream import cli
from biodream.core import config as C

TINY = ["--preset", "debug", "--no-progress"]


def test_help_documents_every_option():
    p = biodream("train", "--help")
    assert p.returncode == 0
    for opt in (
        "--world",
        "--realizations",
        "--games",
        "--dreams",
        "--plan",
        "--preset",
        "--set",
        "--seed",
        "--device",
        "--dtype",
        "--out",
        "--record",
        "--resume",
        "--no-awake-learning",
        "--freeze-model-after",
        "--dream-init",
    ):
        assert opt in p.stdout, opt


EQUIVALENT_SETS = [
    (
        "--games 3 --dreams 0 --plan 4 --no-awake-learning --freeze-model-after 100 --record 1,2 "
        "--stochastic -B 2 --seed 5 --dtype float64 --preset debug",
        "debug",
        "games=3 phases.n_dreams=0 phases.n_fut=4 agent.learn_awake=false "
        "model.freeze_after=100 record=[1,2] agent.stochastic=true model.stochastic=true "
        "realizations=2 seed=5 dtype=float64",
    ),
    (
        "--dream-init start --start-learn 7 --no-dream-learning --online-agent "
        "--checkpoint-every 3 --realizations 4",
        "authors",
        "phases.dream_init=start agent.start_learn=7 agent.learn_dream=false agent_fast=false "
        "checkpoint_every=3 realizations=4",
    ),
    ("", "authors", ""),
    ("--preset paper --record= --games 0", "paper", "record=[] games=0"),
    # --set comes after the flags, so it wins
    ("--games 3 --set games=9 --plan 2 --set phases.n_fut=1", "authors", "games=9 phases.n_fut=1"),
    (
        "--world gym:CartPole-v1 --device cpu --dreams 2",
        "authors",
        "world=gym:CartPole-v1 device=cpu phases.n_dreams=2",
    ),  # fmt: skip
]


@pytest.mark.parametrize("flags,preset,sets", EQUIVALENT_SETS)
def test_train_flags_make_the_config_of_their_set_overrides(flags, preset, sets):
    args = cli.build_parser().parse_args(["train", *flags.split()])
    assert cli.make_config(args) == C.resolve(preset, sets.split())


def test_flags_reach_the_config_as_typed_values():
    args = cli.build_parser().parse_args(["train", "--dreams", "1", "--record", "0,25"])
    assert cli.flag_updates(args) == {"phases": {"n_dreams": 1}, "record": [0, 25]}
    args = cli.build_parser().parse_args(["train", "--stochastic", "--no-awake-learning"])
    updates = cli.flag_updates(args)
    assert updates == {"agent": {"learn_awake": False, "stochastic": True},
                       "model": {"stochastic": True}}  # fmt: skip
    cfg = C.resolve("authors", updates=updates)
    assert cfg.agent.stochastic and cfg.model.stochastic and not cfg.agent.learn_awake


def value_of(cfg, key: str):
    """The value of a dotted config key (``model.lr_W``)."""
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


def _help_entries(text: str) -> dict[str, str]:
    """Each option of a --help text -> its whole entry (wrapped lines joined)."""
    entries: dict[str, str] = {}
    name = None
    for line in text.splitlines():
        if line.startswith("  -"):
            name = line.split()[0].rstrip(",")
            entries[name] = line
        elif name and line.startswith("    "):
            entries[name] += " " + line.strip()
        else:
            name = None
    return entries


def test_config_flags_are_config_keys_with_the_fields_description():
    keys = set(C.known_keys())
    assert all(cli.field_info(k).description for k in keys)  # `biodream params` explains each
    entries = _help_entries(biodream("train", "--help").stdout)

    def squash(text):  # help wraps lines, also at hyphens
        return "".join(text.split())

    presets = {name: C.resolve(name) for name in C.PRESETS}
    for f in cli.CONFIG_FLAGS:
        assert set(f.keys) <= keys, f.flag
        entry = entries[f.flag]
        assert squash(cli.field_info(f.keys[0]).description) in squash(entry), f.flag
        assert all(k in squash(entry) for k in f.keys), f.flag
        if f.short:
            assert f.short in entry
        values = {name: [value_of(cfg, k) for k in f.keys] for name, cfg in presets.items()}
        differs = any(v != values[C.DEFAULT_PRESET] for v in values.values())
        assert ("from the preset" in entry) == differs, entry  # no default a preset changes


@pytest.mark.parametrize(
    "mode",
    [
        [],
        ["--dreams", "0"],
        ["--plan", "1", "--dreams", "0"],
        ["--no-awake-learning", "--freeze-model-after", "10"],
    ],
)
def test_train_smoke_awake_dream_plan(tmp_path, mode):
    out = tmp_path / "run"
    p = biodream(
        "train", *TINY, "--games", "2", "-B", "2", "--record", "1", "--out", str(out), *mode
    )
    assert p.returncode == 0, p.stderr
    assert "run directory" in p.stdout
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["realizations"] == 2 and cfg["preset"] == "debug"
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    for col in (
        "realization",
        "seed",
        "game",
        "interactions",
        "reward",
        "model_xi_error",
        "model_r_error",
        "entropy",
        "agent_rate",
        "model_rate",
        "dream_return",
    ):
        assert col in rows[0]
    assert rows[-1]["interactions"] == str(2 * cfg["phases"]["T"])
    assert (out / "weights.safetensors").exists() and (out / "DONE").exists()
    assert (out / "records" / "game_1.npz").exists()
    if "--dreams" not in mode:
        assert rows[-1]["dream_return"] != ""


def test_set_overrides_are_saved(tmp_path):
    out = tmp_path / "run"
    p = biodream(
        "train",
        *TINY,
        "--games",
        "1",
        "--set",
        "model.lr_W=0.01",
        "--set",
        "agent.c_y=3",
        "--out",
        str(out),
    )
    assert p.returncode == 0, p.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["model"]["lr_W"] == 0.01 and cfg["agent"]["c_y"] == 3


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--world", "tetris"], "pong-ram"),
        (["--preset", "nope"], "authors"),
        (["--set", "model.lr_W=fast"], "model.lr_W"),
        (["--set", "model.nonsense=1"], "unknown parameter"),
        (["--set", "agent.N=0"], "agent.N"),
        (["--games", "-3"], "games"),
        (["--dtype", "float16"], "float32"),
        (["--frobnicate"], "frobnicate"),
        (["--device", "tpu"], "device"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, args, needle):
    line = one_line(
        biodream_here("train", *TINY, "--games", "1", "--out", str(tmp_path / "x"), *args)
    )
    assert needle in line


def test_out_dir_with_another_run_is_left_alone(tmp_path):
    out = tmp_path / "run"
    assert biodream("train", *TINY, "--games", "1", "--out", str(out)).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    line = one_line(biodream("train", *TINY, "--games", "1", "--seed", "7", "--out", str(out)))
    assert "different run" in line
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert before == after


def test_params_and_worlds_list():
    p = biodream("params")
    assert p.returncode == 0 and "model.lr_W" in p.stdout and "paper" in p.stdout
    w = biodream("worlds")
    assert w.returncode == 0 and "pong-ram" in w.stdout
    pr = biodream("presets")
    assert pr.returncode == 0 and "authors (default)" in pr.stdout
    assert "NOT reproduced" in pr.stdout and "mismatch" in pr.stdout  # dynapse says what it lacks


def test_dream_command_writes_strip_and_gif(tmp_path):
    out = tmp_path / "run"
    assert biodream("train", *TINY, "--games", "2", "--out", str(out)).returncode == 0
    p = biodream("dream", str(out))
    assert p.returncode == 0, p.stderr
    for name in ("dream_strip.png", "dream.gif", "dream_xi.npz"):
        assert (out / "dream" / name).stat().st_size > 100
    line = one_line(biodream("dream", str(tmp_path / "nothing")))
    assert "no such run directory" in line
    strip = out / "dream" / "dream_strip.png"
    strip.unlink()
    p = biodream("dream", str(out), "--frames", "3", "--from-step", "1")  # Fig 4B's consecutive
    assert p.returncode == 0, p.stderr
    assert strip.stat().st_size > 100
    line = one_line(biodream_here("dream", str(out), "--frames", "3", "--from-step", "999"))
    assert "--from-step 999" in line


def test_reproduce_list_and_figure(tmp_path):
    out = tmp_path / "fig2c"
    p = biodream(
        "reproduce",
        "fig2c",
        "--preset",
        "debug",
        "--games",
        "2",
        "-B",
        "2",
        "--out",
        str(out),
        "--no-progress",
        "--seed",
        "11",
    )
    assert p.returncode == 0, p.stderr
    assert (out / "fig2c.png").exists() and (out / "stats.csv").exists()
    assert '"seed": 11' in (out / "no-dreaming" / "config.json").read_text()
    assert "Mann-Whitney" in p.stdout
    (out / "fig2c.png").unlink()
    assert biodream("figure", "fig2c", str(out)).returncode == 0
    assert (out / "fig2c.png").exists()
    assert "fig2c" in biodream("list").stdout
    assert "fig9z" in one_line(biodream("reproduce", "fig9z", "--out", str(out)))
    assert "--order" in one_line(biodream_here("reproduce", "fig2c", "--order", "fast"))
    # a protocol goes on from committed records: a done condition is not trained again
    rec = tmp_path / "rec"
    p = biodream("reproduce", "fig2c", "--out", str(out), "--save-records", str(rec))
    assert p.returncode == 0 and "2 record(s) saved" in p.stdout, p.stderr
    assert sorted(f.name for f in (rec / "dreaming").iterdir()) == [
        "DONE", "config.json", "metrics.csv", "timing.json"]  # fmt: skip
    again = tmp_path / "again"
    p = biodream("reproduce", "fig2c", "--preset", "debug", "--games", "2", "-B", "2", "--seed",
                 "11", "--out", str(again), "--recorded", str(rec))  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "0 training run(s), 2 condition(s) already done" in p.stdout
    assert (again / "stats.csv").read_text() == (out / "stats.csv").read_text()
    line = one_line(biodream_here("reproduce", "fig2c", "--recorded", str(tmp_path / "none")))
    assert "--recorded" in line and "no such folder" in line


def test_help_shows_defaults_once_and_a_zero_default():
    text = " ".join(biodream("reproduce", "--help").stdout.split())  # as read, not as wrapped
    assert "(default: None)" not in text and "(default: False)" not in text
    assert "(default: the panel's, 10)" in text and "(default: authors)" in text
    assert "which realization (default: 0)" in biodream("dream", "--help").stdout


def test_reproduce_several_panels_shares_their_conditions(tmp_path):
    tiny = ["--preset", "debug", "--games", "2", "-B", "2", "--no-progress"]
    rec = tmp_path / "rec"
    rec.mkdir()
    p = biodream("reproduce", "fig2c", "fig3c", *tiny, "--out", str(tmp_path), "--jobs", "2",
                 "--recorded", str(rec))  # fmt: skip
    assert p.returncode == 0, p.stderr
    # worker processes' runs recorded as each finished, the copied one at the end
    runs = ("fig2c/no-dreaming", "fig2c/dreaming", "fig3c/planning-n-fut-1", "fig3c/no-planning")
    for run in runs:
        assert json.loads((rec / run / "DONE").read_text())["metrics.csv"], run
    assert (tmp_path / "fig2c" / "fig2c.png").exists()
    assert (tmp_path / "fig3c" / "fig3c.png").exists()
    assert (tmp_path / "fig3c" / "no-planning" / "REUSED").exists()
    p = biodream(
        "reproduce", "fig3d", *tiny, "--out", str(tmp_path / "d"), "--only", "planning-n-fut-2",
        "--order", "listed",
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in (tmp_path / "d").iterdir() if x.is_dir()) == ["planning-n-fut-2"]
    assert "no condition 'x'" in one_line(biodream_here("reproduce", "fig3d", "--skip", "x"))
    # --no-reuse: the finished fig2c "no dreaming" beside it is not copied but trained here
    p = biodream("reproduce", "fig3c", *tiny, "--out", str(tmp_path / "fig3c-again"), "--no-reuse")
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / "fig3c-again" / "no-planning" / "REUSED").exists()
    assert (tmp_path / "fig3c-again" / "no-planning" / "DONE").exists()


def test_encoder_train_tiny(tmp_path):
    out = tmp_path / "enc"
    p = biodream(
        "encoder",
        "train",
        "--world",
        "boxing",
        "--frames",
        "40",
        "--epochs",
        "1",
        "--out",
        str(out),
    )
    assert p.returncode == 0, p.stderr
    assert any(out.glob("*.safetensors")) and any(out.glob("*.json"))
    conv = biodream("encoder", "train", "--arch", "conv", "--frames", "40", "--epochs", "1",
                    "--patience", "1", "--pool", "2", "--out", str(tmp_path / "conv"))  # fmt: skip
    assert conv.returncode == 0, conv.stderr
    meta = json.loads((tmp_path / "conv" / "metrics.json").read_text())
    assert "conv" in json.dumps(meta) and meta["sizes"]["pool"] == 2
    # frames of a trained agent's games join the training frames and get their own held-out
    agent_run = tmp_path / "boxing-run"
    p = biodream("train", "--world", "boxing-pixels", "--preset", "debug", "--games", "1",
                 "--set", f"world_options.encoder={out}", "--set", "phases.T=30",
                 "--no-progress", "--out", str(agent_run))  # fmt: skip
    assert p.returncode == 0, p.stderr
    mixed = tmp_path / "mixed"
    p = biodream("encoder", "train", "--world", "boxing", "--frames", "40", "--epochs", "1",
                 "--agent-run", str(agent_run), "--agent-frames", "20",
                 "--out", str(mixed))  # fmt: skip
    assert p.returncode == 0, p.stderr
    meta = json.loads((mixed / "metrics.json").read_text())
    assert meta["agent_frames"] == [20, 16] and meta["agent_run"] == str(agent_run)
    assert 0 < meta["held_out_agent"]["ratio"] and "held-out agent frames" in p.stdout
    bad = biodream_here(
        "encoder", "train", "--agent-run", str(tmp_path / "none"), "--out", str(mixed)
    )
    assert "Traceback" not in bad.stderr and bad.returncode != 0


def test_layout_benchmark_smoke():
    """benchmarks/layout.py as the README runs it, at a tiny budget; bad input is one line."""
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "layout.py"
    env = dict(os.environ, PYTHONWARNINGS="ignore")

    def layout(*args):
        return subprocess.run([sys.executable, str(script), *args], capture_output=True,
                              text=True, env=env, timeout=300)  # fmt: skip

    p = layout("--B", "1", "--games", "1", "--layouts", "1x1")
    assert p.returncode == 0, p.stderr
    row = [ln for ln in p.stdout.splitlines() if ln.strip().startswith("1x1")]
    assert len(row) == 1 and "1.00x" in row[0], p.stdout
    assert "PxT" in one_line(layout("--layouts", "2y1"))
    assert "positive" in one_line(layout("--games", "0"))


def test_bench_smoke(tmp_path):
    out = tmp_path / "bench.txt"
    p = biodream("bench", "--batches", "1", "--games", "1", "--large", "", "--out", str(out))
    assert p.returncode == 0, p.stderr
    text = out.read_text()
    needles = ("time per realization-game", "emulator", "model learning", "bandwidth floor")
    for needle in (*needles, "agent.kernel=dense model.rec_kernel=dense"):
        assert needle in text
    assert "--batches" in one_line(biodream("bench", "--batches", "x"))


def test_bench_trend_smoke(tmp_path):
    """`bench --trend RUN_DIR`: the run's time per game as it ran and measured from its
    checkpoint; a run without a checkpoint or no run at all is a one-line error."""
    d = tmp_path / "run"
    p = biodream("train", *TINY, "--games", "3", "--checkpoint-every", "1", "--out", str(d))
    assert p.returncode == 0, p.stderr
    p = biodream("bench", "--trend", str(d), "--games", "1")
    assert p.returncode == 0, p.stderr
    assert "0-0:" in p.stdout and "2-2:" in p.stdout  # one stretch per checkpoint
    assert "from the checkpoint" in p.stdout and "ratio" in p.stdout
    assert "not a run directory" in one_line(biodream_here("bench", "--trend", str(tmp_path / "x")))
    (d / "checkpoint" / "state.safetensors").unlink()
    assert "no checkpoint" in one_line(biodream_here("bench", "--trend", str(d)))


def test_encoder_train_refuses_bad_training_options():
    assert "must be > 0" in one_line(biodream("encoder", "train", "--lr", "0"))
    assert "must be >= 1" in one_line(biodream_here("encoder", "train", "--batch-size", "0"))
    assert "must be >= 1 (got -2)" in one_line(biodream_here("reproduce", "fig2c", "--parts", "-2"))
    assert "pool" in one_line(biodream_here("encoder", "train", "--arch", "paper", "--pool", "2"))
    assert "pool" in one_line(biodream_here("encoder", "train", "--pool", "3"))
    p = biodream("encoder", "train", "--help")
    assert "conv (default)" in " ".join(p.stdout.split()) and "--init" in p.stdout


def test_speed_benchmarks_smoke(tmp_path):
    """The benchmark scripts behind docs/performance.md, at tiny budgets."""
    bench = Path(__file__).resolve().parents[2] / "benchmarks"
    env = dict(os.environ, PYTHONWARNINGS="ignore")

    def script(name, *args):
        p = subprocess.run([sys.executable, str(bench / name), *args], capture_output=True,
                           text=True, env=env, timeout=300)  # fmt: skip
        assert p.returncode == 0, p.stderr
        return p.stdout

    out = script("over_a_run.py", "--games", "4", "--every", "2", "--B", "1", "model.N=30",
                 "agent.N=30")  # fmt: skip
    assert "games    0-   1:" in out and "games    2-   3:" in out and "s/game" in out
    assert "B =   1:" in script("batch_sizes.py", "--batches", "1", "--games", "1")
    assert "pong-pixels:" in script("world_step.py", "--steps", "5")
    out = script("branch_warmup.py", "--games", "1", "--rounds", "1", "--realizations", "1")
    assert "one pass per game:" in out and "ratio:" in out
    out = script("dream_cost.py", "--realizations", "1", "--games", "2", "--late", "1")
    assert "dreams / (b) 10 equal updates, late:" in out and "ratio if the dreams" in out
    from biodream.worlds.encoder_training import EncoderRecipe, train_encoder

    enc = tmp_path / "enc"
    train_encoder(EncoderRecipe(frames=64, epochs=1, seed=0, hidden=(8,), code=4, arch="paper"),
                  enc, progress=False)  # fmt: skip
    out = script("pixel_worlds.py", "--rounds", "1", "--B", "1", "--games", "1", "--steps", "5",
                 "--encoder", str(enc), "--encoder-arch", "paper")  # fmt: skip
    assert "Boxing / Pong game" in out and "floor" in out
    d = tmp_path / "run"
    assert biodream("train", *TINY, "--games", "2", "--out", str(d)).returncode == 0
    assert "columns with m = v = 0" in script("dormant_adam.py", str(d))


def test_reproduce_status_shows_each_condition_and_trains_nothing(tmp_path):
    """`reproduce --status` as a user runs it during a long pool: a finished condition, one
    being written (its lock held), one stopped with a checkpoint and a pace, one not started."""
    import fcntl

    import numpy as np
    import torch
    from safetensors.torch import save_file
    from synthetic import write_done

    from biodream.experiments.panels import condition_config, condition_dirs
    from biodream.experiments.registry import get_panel

    panel = get_panel("fig3d")  # five conditions
    dirs = list(condition_dirs(panel, tmp_path).items())
    (l0, d0), (l1, d1), (l2, d2) = dirs[:3]
    write_done(d0, condition_config(panel, l0, games=100), np.zeros((10, 100)))
    # 100 of 2000 games each; l1's blocks hold wall seconds only (as before they held CPU
    # seconds), l2's also CPU seconds: half the wall time (a loaded machine)
    blocks = {
        l1: [[0, 50, 50.0], [50, 50, 100.0]],
        l2: [[0, 50, 50.0, 25.0], [50, 50, 100.0, 50.0]],
    }
    for label, d in ((l1, d1), (l2, d2)):
        d.mkdir(parents=True)
        (d / "config.json").write_text(condition_config(panel, label).to_json())
        (d / "checkpoint").mkdir()
        save_file({"none": torch.zeros(1)}, str(d / "checkpoint" / "state.safetensors"),
                  {"games_done": "100"})  # fmt: skip
        (d / "timing.json").write_text(json.dumps({"seconds": 300.0, "blocks": blocks[label]}))
    fd = os.open(d1 / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a training process holds it
    before = sorted(q.relative_to(tmp_path) for q in tmp_path.rglob("*"))
    try:
        p = biodream("reproduce", "fig3d", "--out", str(tmp_path), "--status")
    finally:
        os.close(fd)
    assert p.returncode == 0, p.stderr
    rows = {line[2:].split("  ")[0]: line for line in p.stdout.splitlines()[2:-1]}
    assert "done" in rows[l0] and "100/100" in rows[l0]
    # l1: 1.5 s per game over the last blocks, 1900 games left = 0.8 h; l2: 0.75 CPU s per
    # game = 0.4 h of one core
    assert "running" in rows[l1] and "100/2000" in rows[l1] and rows[l1].endswith("0.8 h")
    assert "stopped" in rows[l2] and "0.1 h" in rows[l2] and rows[l2].endswith("0.4 h")
    assert "not started" in rows[dirs[3][0]] and rows[dirs[3][0]].endswith("?")
    assert "left: 1.2 h of one core" in p.stdout and "2 run(s) not started" in p.stdout
    assert sorted(q.relative_to(tmp_path) for q in tmp_path.rglob("*")) == before  # no training


def test_oracle_speed_benchmark_smoke():
    """benchmarks/oracle_speed.py at a tiny budget prints the oracle's and the library's
    times per game and the ratio."""
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "oracle_speed.py"
    p = subprocess.run([sys.executable, str(script), "--games", "1", "--batch", "2"],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert re.match(r"pong-ram: numpy float64 oracle \d+ ms per game", lines[0]), p.stdout
    assert [ln.split(":")[0].strip() for ln in lines[1:]] == ["library B=1", "library B=2"]
    assert all(re.search(r"-> \d+\.\dx$", ln) for ln in lines[1:]), p.stdout

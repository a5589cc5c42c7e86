"""The rough edges a newcomer meets first: the Python API at parity with the command line,
the main run's setting written once, worlds that are not Atari, the user's own Gymnasium
env, the dream cost of `biodream stats`, `--set` suggestions, `train --help`, the
throughput tag of TensorBoard, the bare `biodream`, snnTorch's NIR import."""

from __future__ import annotations

import csv
import inspect
import os
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import ENV, biodream, biodream_here, one_line

from biodream import cli
from biodream.core import config as C

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--preset", "debug", "--no-progress"]
SMALL = ["--set", "agent.N=16", "--set", "model.N=16", "--set", "phases.T=6"]


def _rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _debug_cfg(**fields):
    return C.resolve("debug", ["agent.N=16", "model.N=16", "phases.T=6"], **fields)


# ----------------------------------------------------------------------------- 1. the API


def test_api_progress_is_quiet_where_nobody_watches(tmp_path, capsys):
    """progress=None (the default) means: a bar where a person watches; under pytest
    stderr is captured, so no bar."""
    import biodream
    from biodream import api

    assert inspect.signature(api.train).parameters["progress"].default is None
    assert not api.interactive()
    biodream.train(_debug_cfg(games=2), tmp_path / "r", plot=False)
    err = capsys.readouterr().err
    assert "game/s" not in err and "s/game" not in err and "%|" not in err


def test_api_progress_bar_in_a_terminal(tmp_path):
    """The same call with stderr on a terminal (a pseudo-terminal) shows tqdm.auto's bar."""
    import fcntl
    import pty
    import struct
    import termios

    code = textwrap.dedent(f"""
        import biodream
        cfg = biodream.resolve("debug", ["agent.N=16", "model.N=16", "phases.T=6"], games=3)
        biodream.train(cfg, {str(tmp_path / "r")!r}, plot=False)
    """)
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    try:
        cmd = [sys.executable, "-c", code]
        p = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                           stderr=follower, env=ENV, timeout=300)  # fmt: skip
        os.close(follower)
        follower = -1
        chunks = []
        while True:
            try:
                data = os.read(leader, 65536)
            except OSError:  # EIO: nothing left
                break
            if not data:
                break
            chunks.append(data)
    finally:
        if follower >= 0:
            os.close(follower)
        os.close(leader)
    shown = b"".join(chunks).decode(errors="replace")
    assert p.returncode == 0, shown
    assert "3/3" in shown and "game" in shown, shown


def test_api_sets_torch_threads_as_the_command_does(tmp_path, monkeypatch):
    """biodream train --threads N: torch.set_num_threads(N or 1); the API sets the same
    while it trains and gives the caller's setting back."""
    import torch

    import biodream
    import biodream.run.training as training

    seen = []
    real = training.train

    def spy(*args, **kw):  # the real training, with the thread count it ran under noted
        seen.append(torch.get_num_threads())
        return real(*args, **kw)

    monkeypatch.setattr(training, "train", spy)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        biodream.train(_debug_cfg(games=1), tmp_path / "a", plot=False, progress=False)
        biodream.train(_debug_cfg(games=1), tmp_path / "b", plot=False, threads=3)
        assert seen == [1, 3]
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_run_repr_is_one_line(tmp_path):
    import biodream

    run = biodream.train(_debug_cfg(games=2, realizations=2), tmp_path / "r", plot=False)
    text = repr(run)
    assert "\n" not in text and len(text) < 120, text
    assert str(tmp_path / "r") in text and "pong-ram" in text
    assert "2 x 2 games" in text and "done" in text
    assert "agent" not in text and "tau_m" not in text  # not the config
    fresh = biodream.load_run(run.path)
    assert repr(fresh) == text
    (run.path / "DONE").unlink()
    assert "stopped after 2 of 2 games" in repr(fresh)


# ----------------------------------------------------------------------------- 2. main setting

MAKEFILE_MAIN_RUN = (
    "--world pong-ram --realizations 4 --games 500 --dreams 1 "
    "--set inputs.code=population --set agent.lr_W=0 --set model.lr_W=0 "
    "--set agent.update_every_episode=false --set agent.start_learn=50 "
    "--set model.zero_diag=true --set phases.reset_noops=0"
)
"""The Makefile's MAIN_RUN (before the preset main): the reference the new form must make."""
NEW_MAIN_RUN = "--preset main --world pong-ram --realizations 4 --games 500"
"""What the Makefile's run target says."""


def _config_of(cmdline: str) -> C.Config:
    return cli.make_config(cli.build_parser().parse_args(["train", *shlex.split(cmdline)]))


def test_preset_main_makes_the_makefiles_main_run_config():
    assert _config_of(NEW_MAIN_RUN) == _config_of(MAKEFILE_MAIN_RUN)
    assert C.resolve("main") == C.resolve("authors", updates=C.MAIN_SETTING)
    make = (ROOT / "Makefile").read_text()
    m = re.search(r"^MAIN_RUN\s*:=\s*(.*?)\s*(#.*)?$", make, re.M)
    assert m and shlex.split(m.group(1)) == shlex.split(NEW_MAIN_RUN)  # read, never copied


def test_the_example_and_the_api_page_read_the_one_setting():
    example = (ROOT / "examples" / "train_and_plot.py").read_text()
    page = (ROOT / "docs" / "api.md").read_text()
    snippet = re.search(r"```python\n(.*?)```", page, re.S).group(1)  # what test_new_user runs
    for text in (example, snippet):
        assert "MAIN_SETTING" in text
        assert "inputs.code=population" not in text  # no copy of the setting
    assert "MAKE_RUN" not in example


def test_resume_accepts_preset_main_only_for_its_setting(tmp_path):
    common = ["--games", "1", "--no-progress", *SMALL, "--set", "phases.T_startup=2"]
    main_run, plain = tmp_path / "main", tmp_path / "plain"
    assert biodream_here("train", "--preset", "main", *common, "--out", main_run).returncode == 0
    assert biodream_here("train", *common, "--out", plain).returncode == 0
    assert biodream_here("train", "--resume", main_run, "--preset", "main").returncode == 0
    line = one_line(biodream_here("train", "--resume", plain, "--preset", "main"))
    assert "would change it" in line, line


# ----------------------------------------------------------------------------- 3. not Atari


def test_start_up_frames_default_per_world():
    assert C.resolve(world="gym:CartPole-v1").phases.T_startup == 0
    assert C.resolve("debug", world="gym:CartPole-v1").phases.T_startup == 0
    cp = "gym:CartPole-v1"
    assert C.resolve(world=cp, overrides=["phases.T_startup=7"]).phases.T_startup == 7
    assert C.resolve(world=cp, updates={"phases": {"T_startup": 3}}).phases.T_startup == 3
    assert C.resolve(world=cp).agent.start_learn == 0
    assert C.resolve(world=cp, overrides=["agent.start_learn=5"]).agent.start_learn == 5
    for name in C.PRESETS:  # Atari keeps every preset's own value
        own = C.build_config(C.PRESETS[name])
        assert C.resolve(name).phases.T_startup == own.phases.T_startup
        assert C.resolve(name).agent.start_learn == own.agent.start_learn
        for world in ("pong-pixels", "boxing-pixels", "gym:ALE/Pong-v5"):
            assert C.resolve(name, world=world).phases.T_startup == C.resolve(name).phases.T_startup


def test_cartpole_plays_by_default(tmp_path):
    """No --set: the agent acts in every game (before: 20 NOOP start-up frames ended every
    CartPole episode first, reward 0, 0 agent steps)."""
    out = tmp_path / "cp"
    p = biodream_here("train", "--world", "gym:CartPole-v1", "--games", "20", "-B", "2",
                      "--no-progress", "--set", "agent.N=100", "--set", "model.N=100",
                      "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "warning" not in p.stderr
    rows = _rows(out)
    assert len(rows) == 40
    assert all(int(r["steps"]) >= 8 for r in rows)  # CartPole needs 8+ pushes to fall
    assert all(float(r["reward"]) == int(r["steps"]) for r in rows)  # +1 per step
    cfg = C.load_config(str(out / "config.json"))
    assert cfg.phases.T_startup == 0 and cfg.agent.start_learn == 0  # the world's defaults
    # and the agent learns from game 0: its weights are not those of the same run with its
    # learning off (same seed, same initial weights). Whether CartPole's reward then rises
    # is another matter: with the paper's rule it does not in 20 games (getting-started).
    off = tmp_path / "off"
    p = biodream_here("train", "--world", "gym:CartPole-v1", "--games", "20", "-B", "2",
                      "--no-progress", "--set", "agent.N=100", "--set", "model.N=100",
                      "--set", "agent.learn_awake=false", "--set", "agent.learn_dream=false",
                      "--out", off)  # fmt: skip
    assert p.returncode == 0, p.stderr
    from biodream.run.checkpoints import load_weights

    learned = load_weights(out / "weights.safetensors")
    frozen = load_weights(off / "weights.safetensors")
    assert not (learned["agent.R_pi"] == frozen["agent.R_pi"]).all()
    assert (learned["agent.W_in"] == frozen["agent.W_in"]).all()  # the same start


def test_a_game_without_an_agent_step_is_one_warning(tmp_path):
    out = tmp_path / "cp"
    p = biodream_here("train", "--world", "gym:CartPole-v1", "--games", "3", "--no-progress",
                      *SMALL, "--set", "phases.T_startup=40", "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr
    warnings = [ln for ln in p.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "phases.T_startup" in warnings[0], p.stderr
    assert all(int(r["steps"]) == 0 for r in _rows(out))


# ----------------------------------------------------------------------------- 4. own env

MY_ENV = '''
import gymnasium as gym
import numpy as np


class MyEnv(gym.Env):
    """Ten steps; action 1 pays +1. Its constructor takes no render_mode."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(0.0, 1.0, (2,), np.float64)
        self.action_space = gym.spaces.Discrete(2)
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t / 10, float(action)]), float(action == 1), self.t >= 10, False, {}


gym.register("MyEnv-v0", entry_point="{module}:MyEnv")
'''


def _write_env(folder: Path, module: str) -> None:
    (folder / f"{module}.py").write_text(MY_ENV.replace("{module}", module))


def test_own_env_from_the_current_folder(tmp_path):
    """`biodream train --world gym:my_env:MyEnv-v0` in the folder of my_env.py, as a user
    runs it (the console script, whose sys.path does not hold the current folder)."""
    _write_env(tmp_path, "my_env")
    p = biodream("train", "--world", "gym:my_env:MyEnv-v0", *TINY, "--games", "2",
                 "--out", "r", cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    rows = _rows(tmp_path / "r")
    assert len(rows) == 2 and all(int(r["steps"]) == 10 for r in rows)
    assert "render_mode" not in p.stderr


def test_own_env_on_resume_needs_the_user_to_name_it(tmp_path, monkeypatch):
    """A run directory never chooses a module to import from the current folder by itself:
    --resume imports it again only when --world names it (or it is found elsewhere)."""
    module = "front_door_env_resume"  # not imported before in this process
    _write_env(tmp_path, module)
    run = tmp_path / "r"
    world = f"gym:{module}:MyEnv-v0"
    p = biodream("train", "--world", world, *TINY, "--games", "1", "--out", run, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    (run / "DONE").unlink()  # a run to continue: its worlds are made again
    monkeypatch.chdir(tmp_path)
    assert module not in sys.modules
    line = one_line(biodream_here("train", "--resume", "r", "--no-progress"))
    assert "installed module" in line and module not in sys.modules
    p = biodream_here("train", "--resume", "r", "--world", world, "--no-progress")
    assert p.returncode == 0, p.stderr


def test_own_env_on_pythonpath_resumes_from_another_folder(tmp_path):
    module = "front_door_env_path"
    _write_env(tmp_path, module)
    run = tmp_path / "r"
    p = biodream("train", "--world", f"gym:{module}:MyEnv-v0", *TINY, "--games", "1",
                 "--out", run, cwd=tmp_path)  # fmt: skip
    assert p.returncode == 0, p.stderr
    (run / "DONE").unlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(ENV, PYTHONPATH=str(tmp_path))  # a folder on PYTHONPATH, not the current one
    p = biodream("train", "--resume", run, "--no-progress", cwd=elsewhere, env=env)
    assert p.returncode == 0, p.stderr


# ----------------------------------------------------------------------------- 5. dream cost


def test_stats_counts_the_dreams_before_start_learn(tmp_path):
    """With agent.update_every_episode (the authors' bookkeeping) dreams run from game 0,
    before start_learn: every one of them costs."""
    from biodream.interop.cost import cost_report

    out = tmp_path / "r"
    p = biodream_here("train", *TINY, "--games", "3", "--start-learn", "5", "--set",
                      "agent.update_every_episode=true", "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert all(r["dream_return"] != "" for r in _rows(out))  # it dreamed after every game
    ph = C.load_config(str(out / "config.json")).phases
    dream = cost_report(out)["per_game"]["dream"]
    assert dream["model_steps"] == ph.n_dreams * (ph.T_warmup + ph.T_dream)
    assert dream["synops"] > 0
    assert cost_report(out)["per_game"]["planning"]["agent_steps"] == 0


def test_stats_counts_no_dream_that_did_not_happen(tmp_path):
    from biodream.interop.cost import cost_report

    out = tmp_path / "r"
    p = biodream_here("train", *TINY, "--games", "3", "--start-learn", "2", "--out", out)
    assert p.returncode == 0, p.stderr
    ph = C.load_config(str(out / "config.json")).phases
    dreamed = sum(r["dream_return"] != "" for r in _rows(out)) / 3
    assert dreamed == pytest.approx(1 / 3)  # game 2 only
    dream = cost_report(out)["per_game"]["dream"]
    assert dream["model_steps"] == pytest.approx(dreamed * ph.n_dreams * (ph.T_warmup + ph.T_dream))


# ----------------------------------------------------------------------------- 6. --set


@pytest.mark.parametrize(
    "key, hint",
    [
        ("model.lr_w", "model.lr_W"),
        ("phases.n_dream", "phases.n_dreams"),
        ("MODEL.LR_W", "model.lr_W"),
        ("agent.start_lern", "agent.start_learn"),
        ("lr_W", "agent.lr_W, model.lr_W"),
    ],
)
def test_set_suggests_the_nearest_keys(key, hint):
    line = one_line(biodream_here("train", "--set", f"{key}=1", "--no-progress"))
    assert f"did you mean {hint}" in line, line


def test_set_without_a_near_key_points_to_params():
    line = one_line(biodream_here("train", "--set", "zzz.qqq=1"))
    assert "biodream params" in line and "did you mean" not in line


# ----------------------------------------------------------------------------- 7. --help

TRAIN_OPTIONS = (
    "--realizations -B --games --dreams --plan --dream-init --start-learn --no-awake-learning "
    "--no-dream-learning --freeze-model-after --stochastic --online-agent --record "
    "--checkpoint-every --out --resume --trust-pickle --no-progress --tensorboard --world "
    "--preset --set --seed --device --dtype --threads"
).split()
"""Every option of `biodream train` before its help was grouped: none renamed or lost."""


def test_train_help_is_grouped_with_examples():
    text = biodream_here("train", "--help").stdout
    heads = ["what to run:", "size:", "learning, dreaming and planning:", "output:",
             "performance:", "examples:"]  # fmt: skip
    at = [text.index(h) for h in heads]
    assert at == sorted(at), at
    assert text.index("--world WORLD") < text.index("--preset PRESET") < text.index("--games")
    assert text.index("--world WORLD") < text.index("size:")
    examples = text[text.index("examples:") :].splitlines()[1:]
    assert sum(ln.strip().startswith("biodream train") for ln in examples) >= 2
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["train"]
    names = {s for a in sub._actions for s in a.option_strings} - {"-h", "--help"}
    assert names == set(TRAIN_OPTIONS)


# ----------------------------------------------------------------------------- 8. SPS


def test_tensorboard_has_a_throughput_tag(tmp_path):
    pytest.importorskip("tensorboard")
    from biodream.interop.tensorboard import read_scalars

    out, tb = tmp_path / "r", tmp_path / "tb"
    p = biodream_here("train", *TINY, *SMALL, "--games", "3", "--out", out, "--tensorboard", tb)
    assert p.returncode == 0, p.stderr
    mean = read_scalars(tb / "r")["."]
    steps = sorted(mean["charts/episodic_return"])
    for tag in ("charts/SPS", "time/fps"):
        assert sorted(mean[tag]) == steps, tag  # one per game, at the run's global step
    assert all(v > 0 for v in mean["charts/SPS"].values())
    assert all(v == int(v) for v in mean["time/fps"].values())


# ----------------------------------------------------------------------------- 9. no command


def test_no_command_is_one_line_without_a_doubled_prefix():
    line = one_line(biodream_here())
    assert line.startswith("biodream: error: ") and "biodream: error: biodream" not in line
    assert "no command" in line and "train" in line
    line = one_line(biodream_here("train", "--games", "x"))
    assert line.startswith("biodream: error: train: argument --games")


def test_no_command_as_a_user_runs_it():
    p = biodream()
    assert "biodream: error: biodream" not in p.stderr and "no command" in one_line(p)


# ----------------------------------------------------------------------------- 10. NIR


def test_snntorch_import_takes_no_node_map():
    """Why the faithful graph's LI nodes cannot be mapped for snnTorch (docs/interop.md):
    import_from_nir takes only the graph, its node map is fixed inside it, without LI
    (the failure itself is pinned by test_interop.py::test_nir_gap_in_snntorch_is_pinned)."""
    pytest.importorskip("nir")
    imp = pytest.importorskip("snntorch.import_nir")
    import nir

    assert list(inspect.signature(imp.import_from_nir).parameters) == ["graph"]
    mapped = set(re.findall(r"nir\.(\w+):", inspect.getsource(imp.import_from_nir)))
    assert "LIF" in mapped and "LI" not in mapped, mapped
    assert nir.LI is not nir.LIF


# ----------------------------------------------------------------------------- doc texts


def test_api_page_lists_every_preset():
    row = next(ln for ln in (ROOT / "docs" / "api.md").read_text().splitlines()
               if ln.startswith("| `biodream.resolve("))  # fmt: skip
    for name in C.PRESETS:
        assert f"`{name}`" in row, name


def test_dreams_that_pay_says_what_it_is_now():
    head = (ROOT / "docs" / "dreams-that-pay.md").read_text()[:1500]
    assert "no variant is implemented or run yet" not in head
    assert "neither pays" in head

"""biodream in its ecosystem (issue 17): TensorBoard, DreamEnv, NIR export, cost report.

One tiny run (preset debug) is trained once, as a user would, and every interop command
is run on it."""

from __future__ import annotations

import csv
import importlib
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import biodream, biodream_here, one_line

pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("interop")
    out, tb = root / "run", root / "tb"
    p = biodream("train", "--preset", "debug", "--no-progress", "-B", "2", "--games", "4",
                 "--record", "3", "--out", str(out), "--tensorboard", str(tb))  # fmt: skip
    assert p.returncode == 0, p.stderr
    return out, tb


def _rows(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


# ----------------------------------------------------------------------------- TensorBoard


def test_tensorboard_scalars_equal_metrics_csv(tiny):
    """SB3/CleanRL tag names, step = interactions, one folder per run (named as the run),
    r<b>/ per realization and their mean in the run's folder, hparams from config.json."""
    pytest.importorskip("tensorboard")
    from biodream.interop.tensorboard import read_hparams, read_scalars

    out, tb = tiny
    assert [p.name for p in tb.iterdir()] == [out.name]  # a subfolder per run, not DIR's root
    sc = read_scalars(tb / out.name)
    assert sorted(sc) == [".", "r0", "r1"]
    rows = _rows(out)
    n = 0
    cols = {"reward": "charts/episodic_return", "steps": "charts/episodic_length",
            "entropy": "losses/entropy", "model_xi_error": "losses/model_xi_error",
            "model_r_error": "losses/model_r_error", "dream_return": "charts/dream_return",
            "agent_rate": "charts/agent_rate"}  # fmt: skip
    for r in rows:
        b, step = int(r["realization"]), int(r["interactions"])
        for k, tag in cols.items():
            if r[k] == "":
                assert step not in sc[f"r{b}"].get(tag, {}), (k, b, step)
                continue
            got = sc[f"r{b}"][tag][step]
            assert got == pytest.approx(float(r[k]), rel=1e-6, abs=1e-7), (k, b, step)
            n += 1
    assert n >= 4 * 2 * 6  # every game of both realizations, dream_return after start_learn
    for g in range(4):  # the mean over realizations, at their mean interactions
        rg = [r for r in rows if int(r["game"]) == g]
        step = int(np.mean([int(r["interactions"]) for r in rg]))
        mean = np.mean([float(r["reward"]) for r in rg])
        assert sc["."]["charts/episodic_return"][step] == pytest.approx(mean, abs=1e-6)
        r0 = [float(r["reward"]) for r in rows if r["realization"] == "0"][: g + 1]
        step0 = int([r for r in rows if r["realization"] == "0"][g]["interactions"])
        assert sc["r0"]["rollout/ep_rew_mean"][step0] == pytest.approx(np.mean(r0), abs=1e-6)
    hp = read_hparams(tb / out.name)
    cfg = json.loads((out / "config.json").read_text())
    assert hp["agent.N"] == cfg["agent"]["N"] and hp["world"] == cfg["world"]
    assert hp["phases.T"] == cfg["phases"]["T"] and hp["preset"] == "debug"


def _equal_to_metrics(run_dir, log_dir) -> int:
    from biodream.interop.tensorboard import read_scalars

    sc, n = read_scalars(log_dir), 0
    for r in _rows(run_dir):
        b, step = int(r["realization"]), int(r["interactions"])
        got = sc[f"r{b}"]
        assert got["charts/episodic_return"][step] == pytest.approx(float(r["reward"]), abs=1e-7)
        assert got["losses/entropy"][step] == pytest.approx(float(r["entropy"]), rel=1e-6)
        n += 1
    return n


def test_tensorboard_from_reproduce_workers_and_sweep(tmp_path):
    """reproduce (two worker processes, one per condition) and sweep log each run in its own
    TensorBoard folder, named as its run directory, equal to its metrics.csv."""
    pytest.importorskip("tensorboard")
    tb = tmp_path / "tb"
    out = str(tmp_path / "fig2c")
    p = biodream("reproduce", "fig2c", "-B", "2", "--games", "3", "--preset", "debug",
                 "--jobs", "2", "--no-progress", "--out", out,
                 "--tensorboard", str(tb))  # fmt: skip
    assert p.returncode == 0, p.stderr
    for cond in ("no-dreaming", "dreaming"):
        assert _equal_to_metrics(tmp_path / "fig2c" / cond, tb / cond) == 6
    sw, tbs = str(tmp_path / "sw"), str(tmp_path / "tbs")
    p = biodream("sweep", "--grid", "agent.c_y=3,5", "--games", "2", "--preset", "debug",
                 "--no-progress", "--out", sw, "--tensorboard", tbs)  # fmt: skip
    assert p.returncode == 0, p.stderr
    for point in ("agent.c_y=3", "agent.c_y=5"):
        assert _equal_to_metrics(tmp_path / "sw" / point, tmp_path / "tbs" / point) == 2


def test_tensorboard_resumed_run_replaces_the_replayed_games(tiny, tmp_path):
    """A resumed run's logger purges the games replayed after the checkpoint (no doubles)
    and refills SB3's 100-game window from metrics.csv."""
    pytest.importorskip("tensorboard")
    from biodream.core.config import build_config
    from biodream.interop.tensorboard import TensorBoardLogger, read_scalars

    out, _ = tiny
    cfg = build_config(json.loads((out / "config.json").read_text()))
    rows = _rows(out)
    first = TensorBoardLogger(tmp_path / "tb", cfg, out)
    for g in range(4):
        first([r for r in rows if int(r["game"]) == g])
    first.close()
    again = TensorBoardLogger(tmp_path / "tb", cfg, out)  # as if killed after game 1's checkpoint
    changed = [dict(r, reward=str(float(r["reward"]) + 1)) for r in rows if int(r["game"]) >= 2]
    for g in (2, 3):
        again([r for r in changed if int(r["game"]) == g])
    again.close()
    sc = read_scalars(tmp_path / "tb")["r0"]
    r0 = [r for r in rows if r["realization"] == "0"]
    got = sc["charts/episodic_return"]
    assert sorted(got) == [int(r["interactions"]) for r in r0]  # every game once
    for r in r0:
        plus = 1 if int(r["game"]) >= 2 else 0
        assert got[int(r["interactions"])] == pytest.approx(float(r["reward"]) + plus, abs=1e-6)
    want = np.mean([float(r["reward"]) for r in r0]) + 0.5  # games 0, 1 as they were; 2, 3 + 1
    assert sc["rollout/ep_rew_mean"][int(r0[3]["interactions"])] == pytest.approx(want, abs=1e-6)


def test_tensorboard_missing_package_is_one_line(tmp_path):
    code = (
        "import sys; sys.modules['torch.utils.tensorboard'] = None\n"
        "from biodream.cli import main\n"
        f"sys.exit(main(['train', '--preset', 'debug', '--no-progress', '--games', '1', "
        f"'--out', {str(tmp_path / 'r')!r}, '--tensorboard', {str(tmp_path / 'tb')!r}]))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "tensorboard" in one_line(p)


# ----------------------------------------------------------------------------- DreamEnv


def test_dream_env_passes_check_env(tiny):
    from gymnasium.utils.env_checker import check_env

    from biodream.interop.dream_env import DreamEnv

    env = DreamEnv(tiny[0], realization=1)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert np.all(obs >= env.xi_min - 1e-3) and np.all(obs <= env.xi_max + 1e-3)
    steps = 0
    while True:
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        steps += 1
        assert not term and isinstance(r, float)
        if trunc:
            break
    assert steps == env.cfg.phases.T_dream


def test_gym_make_dream_passes_check_env_without_a_warning(tiny):
    """gymnasium.make("biodream/Dream-v0", run_dir=...) after import biodream: check_env
    (render check included) with every warning an error, and frames drawn from ξ."""
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    importlib.import_module("biodream")  # registers biodream/Dream-v0

    env = gym.make("biodream/Dream-v0", run_dir=tiny[0], realization=1, render_mode="rgb_array")
    assert env.spec is not None and env.spec.id == "biodream/Dream-v0"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something drawn
    env.step(0)
    env.close()
    with pytest.warns(UserWarning), pytest.raises(Exception, match="render_mode"):
        gym.make("biodream/Dream-v0", run_dir=tiny[0], render_mode="ansi")


def test_dream_env_renders_pong_ram_as_the_world_draws_it(tmp_path):
    """Pong from RAM: the rendered frame is the world's own drawing of the dreamed ξ."""
    from biodream.interop.dream_env import DreamEnv
    from biodream.worlds.atari import draw_pong

    out = tmp_path / "pong"
    p = biodream("train", "--preset", "debug", "--world", "pong-ram", "--no-progress", "-B", "1",
                 "--games", "1", "--out", str(out))  # fmt: skip
    assert p.returncode == 0, p.stderr
    env = DreamEnv(out, render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(env.render(), draw_pong(*obs[:4].astype(float)))
    assert env.xi_in(obs).dtype == np.float32 and env.xi_in_space.contains(env.xi_in(obs))
    env.close()


def test_dream_env_replays_the_recorded_dream(tiny):
    """The last game's dream, recorded by the run, is what DreamEnv gives for the same start
    state and actions: the model's weights do not change in dreams, so they are the final."""
    from biodream.interop.dream_env import DreamEnv

    out, _ = tiny
    rec = np.load(out / "records" / "dream_3.npz")
    b = 1
    act = rec["action"][:, b]
    warm = int((act < 0).sum())
    xi = rec["xi"][:, b]
    env = DreamEnv(out, realization=b, warmup=warm)
    obs, _ = env.reset(options={"xi0": xi[0]})
    assert not np.allclose(xi[-1], xi[0])  # the dream moved
    np.testing.assert_allclose(obs, xi[0], rtol=0, atol=1e-4)
    for t in range(warm, len(act)):
        obs, r, *_ = env.step(int(act[t]))
        assert np.all(np.abs(obs - xi[t + 1]) <= 1e-4 * (1 + np.abs(xi[t + 1]))), t
        assert r == pytest.approx(rec["model.r_hat"][t, b], rel=1e-4, abs=1e-5)


# ----------------------------------------------------------------------------- NIR


def test_nir_read_back_keeps_every_weight(tiny, tmp_path):
    nir = pytest.importorskip("nir")
    from safetensors.numpy import load_file

    out, _ = tiny
    p = biodream(
        "export", str(out), "--format", "nir", "--realization", "1", "--out", str(tmp_path)
    )
    assert p.returncode == 0, p.stderr
    w = {k: v[1] for k, v in load_file(str(out / "weights.safetensors")).items()}
    cfg = json.loads((out / "config.json").read_text())
    for mod, readouts in (
        ("agent", {"logits": cfg["agent"]["c_y"] * w["agent.R_pi"]}),
        ("model", {"dxi_hat": w["model.R_xi"], "r_hat": w["model.R_r"]}),
    ):
        g = nir.read(str(tmp_path / f"{mod}.nir"))
        c = cfg[mod]
        np.testing.assert_array_equal(g.nodes["w_rec"].weight, w[f"{mod}.W"])
        np.testing.assert_array_equal(g.nodes["w_in"].weight, w[f"{mod}.W_in"])
        np.testing.assert_allclose(g.nodes["w_in"].bias, c["h"])
        for name, R in readouts.items():
            np.testing.assert_allclose(g.nodes[f"readout_{name}"].weight, R, rtol=1e-6)
        np.testing.assert_allclose(g.nodes["lif"].tau, c["tau_m"] * 1e-3)
        np.testing.assert_allclose(g.nodes["syn"].tau, c["tau_s"] * 1e-3)
        np.testing.assert_allclose(g.nodes["ro_filter"].tau, c["tau_ro"] * 1e-3)
        assert float(g.metadata["w_res"]) == c["w_res"] and float(g.metadata["V_0"]) == c["V_0"]
        assert ("syn", "lif") in [tuple(e) for e in g.edges]


def test_nir_graph_and_metadata_reproduce_the_recorded_game(tiny):
    """The graph's weights + metadata rebuild the agent's spikes of a recorded game."""
    pytest.importorskip("nir")
    from biodream.core.config import build_config
    from biodream.interop.nir_export import biodream_spikes, module_graph

    out, _ = tiny
    cfg = build_config(json.loads((out / "config.json").read_text()))
    rec = np.load(out / "records" / "game_3.npz")
    b, t0 = 0, cfg.phases.T_startup
    s = rec["agent.s"][t0:, b]
    n = int(np.isfinite(s[:, 0]).sum())
    x = (rec["xi"][t0 : t0 + n, b] - rec["world.xi_offset"]) / rec["world.xi_scale"]
    g = module_graph("agent", cfg.agent, rec["agent.W"][b], rec["agent.W_in"][b],
                     {"logits": rec["agent.R_pi"][b]}, "xi_in", {})  # fmt: skip
    mine = biodream_spikes(g, x)
    assert s[:n].sum() > 0
    assert (mine == s[:n]).mean() >= 0.99


def test_snntorch_imports_the_exported_agent(tiny, tmp_path):
    nir = pytest.importorskip("nir")
    pytest.importorskip("snntorch")
    pytest.importorskip("nirtorch")
    import torch

    from biodream.interop.nir_export import (
        biodream_spikes,
        export_nir,
        snntorch_profile,
        snntorch_spikes,
        spike_agreement,
    )

    g = nir.read(str(export_nir(tiny[0], 0, tmp_path)[0]))
    prof = snntorch_profile(g)
    from snntorch.import_nir import import_from_nir

    net = import_from_nir(snntorch_profile(g))
    lin = {tuple(m.weight.shape): m.weight.detach().numpy() for m in net.modules()
           if isinstance(m, torch.nn.Linear)}  # fmt: skip
    N = g.nodes["w_rec"].weight.shape[0]
    np.testing.assert_allclose(lin[(N, N)], prof.nodes["w_rec"].weight, rtol=1e-6)
    rng = np.random.default_rng(0)
    x = np.clip(0.5 + np.cumsum(rng.normal(0, 0.05, (200, 4)), 0), 0, 1)
    ag = spike_agreement(biodream_spikes(g, x), snntorch_spikes(g, x))
    assert 0 <= ag["identical_fraction"] <= 1 and ag["rate_other"] > 0


def test_nir_gap_in_snntorch_is_pinned(tiny):
    """What blocks an external simulator, pinned (docs/interop.md): snnTorch's importer has
    no LI node, so the faithful graph does not import; the lossy profile it does import
    stays far from the recorded game's spikes, which the graph + metadata rebuild to
    >= 99 %. If a release of snnTorch imports LI, or its import reproduces the game, this
    test fails: then use it and update docs/interop.md."""
    nir = pytest.importorskip("nir")
    pytest.importorskip("snntorch")
    pytest.importorskip("nirtorch")
    import contextlib
    import io

    from snntorch.import_nir import import_from_nir

    from biodream.interop.nir_export import biodream_spikes, export_nir, snntorch_spikes

    out, _ = tiny
    g = nir.read(str(export_nir(out, 0, out / "nir-gap")[0]))
    with pytest.raises(ValueError, match=r"Unknown node type .*LI"):
        with contextlib.redirect_stdout(io.StringIO()):
            import_from_nir(g)
    cfg = json.loads((out / "config.json").read_text())
    rec = np.load(out / "records" / "game_3.npz")
    t0 = cfg["phases"]["T_startup"]
    s = rec["agent.s"][t0:, 0]
    n = int(np.isfinite(s[:, 0]).sum())
    x = (rec["xi"][t0 : t0 + n, 0] - rec["world.xi_offset"]) / rec["world.xi_scale"]
    assert (biodream_spikes(g, x) == s[:n]).mean() >= 0.99
    assert (snntorch_spikes(g, x) == s[:n]).mean() < 0.99


def test_missing_nir_names_the_nir_extra(tiny, tmp_path):
    code = (
        "import sys; sys.modules['nir'] = None\n"
        "from biodream.cli import main\n"
        f"sys.exit(main(['export', {str(tiny[0])!r}, '--out', {str(tmp_path)!r}]))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "biodream[nir]" in one_line(p)


# ----------------------------------------------------------------------------- cost


def test_stats_counts_from_metrics_and_config(tiny):
    out, _ = tiny
    p = biodream("stats", str(out))
    assert p.returncode == 0, p.stderr
    assert "SynOp" in p.stdout and "23.6 pJ" in p.stdout
    rep = json.loads((out / "cost.json").read_text())
    rows = _rows(out)
    cfg = json.loads((out / "config.json").read_text())
    Na, Nm = cfg["agent"]["N"], cfg["model"]["N"]
    ra = np.mean([float(r["agent_rate"]) for r in rows])
    rm = np.mean([float(r["model_rate"]) for r in rows])
    assert rep["per_step"]["agent"]["synops"] == pytest.approx(ra * Na * (Na - 1 + 3))
    assert rep["per_step"]["model"]["synops"] == pytest.approx(rm * Nm * (Nm - 1 + 4 + 1))
    aw = rep["per_game"]["awake"]
    steps = np.mean([float(r["steps"]) for r in rows])
    assert aw["model_steps"] == pytest.approx(cfg["phases"]["T_startup"] + steps)
    assert aw["energy_uJ"] == pytest.approx(aw["synops"] * 23.6e-6)
    learn = np.mean([int(r["game"]) >= cfg["agent"]["start_learn"] for r in rows])
    ph = cfg["phases"]
    assert rep["per_game"]["dream"]["model_steps"] == pytest.approx(
        learn * ph["n_dreams"] * (ph["T_warmup"] + ph["T_dream"])
    )
    assert rep["memory"]["parameters"]["agent"] == Na * Na + Na * 4 + 3 * Na


@pytest.mark.parametrize(
    "args, words",
    [
        (["stats", "/no/such/run"], "no such run"),
        (["export", "/no/such/run"], "no such run"),
        (["export", "RUN", "--format", "onnx"], "unknown export format"),
        (["export", "RUN", "--realization", "7"], "realization 7"),
    ],
)
def test_interop_bad_input_is_one_line(tiny, args, words):
    args = [str(tiny[0]) if a == "RUN" else a for a in args]
    assert words in one_line(biodream_here(*args))

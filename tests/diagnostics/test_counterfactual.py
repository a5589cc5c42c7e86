"""``biodream diagnose --counterfactual`` (issue 25 §3) on a tiny trained run, and its
summary on synthetic rollouts whose answer is known."""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import numpy as np
import pytest

from biodream import variants
from biodream.cli import main
from biodream.core.config import resolve
from biodream.core.networks import UpdateCapture
from biodream.core.phases import awake
from biodream.diagnostics import counterfactual as cf
from biodream.diagnostics.dream_effect import capture_config
from biodream.diagnostics.dream_viewer import trained_system
from biodream.run.training import train
from biodream.worlds import make_world

SETS = ["agent.start_learn=0", "model.N=40", "agent.N=40", "phases.T=60", "phases.T_startup=5"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    cfg = resolve("authors", SETS, world="pong-ram", realizations=2, games=2, dtype="float64")
    return Path(train(cfg, tmp_path_factory.mktemp("cf") / "run", progress=False))


def test_the_instrument_on_a_tiny_run(run, tmp_path):
    weights = hashlib.sha256((run / "weights.safetensors").read_bytes()).hexdigest()
    paths = cf.counterfactual(run, tmp_path, games=1, ks=(0, 3), every=20, progress=False)
    assert [p.name for p in paths] == ["counterfactual.csv", "counterfactual.npz"]
    assert hashlib.sha256((run / "weights.safetensors").read_bytes()).hexdigest() == weights
    with open(paths[0]) as f:
        rows = list(csv.DictReader(f))
    assert [int(r["k"]) for r in rows] == [0, 3]
    d = dict(np.load(paths[1]))
    S, K, H, B = d["emu_r"].shape
    assert (S, K, H, B) == (3, 3, 4, 2)  # starts at agent steps 0, 20, 40
    assert int(rows[0]["sim_steps"]) == S * K * H * B
    for a in range(K):  # the first action is the one asked for, in both worlds
        assert (d["emu_a"][:, a, 0] == a).all() and (d["mod_a"][:, a, 0] == a).all()
    # the rows are the summary of the saved rollouts
    again = cf.summarize(d, (0, 3), K)
    for r, s in zip(rows, again, strict=True):
        for key, v in s.items():
            assert float(r[key]) == pytest.approx(v, nan_ok=True), key
    # persistence: the change of ξ itself
    k = 3
    true_d = d["emu_xi"][:, 1, k] - d["xi0"]
    assert float(rows[1]["persist_rmse_a1"]) == pytest.approx(np.sqrt((true_d**2).mean()))
    # the emulator's rollouts are the real game's states stepped on their actions: the same
    # game again (same streams), its state at each start restored in a fresh emulator
    cfg = capture_config(resolve("authors", SETS, world="pong-ram", realizations=2, games=2,
                          dtype="float64"), n_fut=0, n_dreams=0, dream_branch=1,
                  branch_dynamics="emulator", branch_reward="model")  # fmt: skip
    system, _ = trained_system(run, cfg)
    hooks = variants.build(system)
    UpdateCapture(system.agent)
    carry = awake(system, hooks, 2 + cf.GAME_OFFSET).carry
    states, _ = carry.states
    xs = carry.inputs.xi
    for s, j in enumerate((0, 20, 40)):
        np.testing.assert_array_equal(d["xi0"][s], xs[5 + j].numpy())
        for a in range(K):
            for b in range(B):
                w = make_world("pong-ram", 1)
                w.restore_state(states[j][b])
                for h in range(H):
                    x, r, _ = w.step(int(d["emu_a"][s, a, h, b]))
                    np.testing.assert_array_equal(x, d["emu_xi"][s, a, h, b])
                    assert r == d["emu_r"][s, a, h, b]
    # the action matters in the emulator: the own paddle (player_y) after 1 + 3 steps
    assert not np.array_equal(d["emu_xi"][:, 1, 3, :, 2], d["emu_xi"][:, 2, 3, :, 2])


def test_the_cli_writes_the_instrument(run, tmp_path, capsys):
    assert main(["diagnose", str(run), "--counterfactual", "--games", "1", "--ks", "1",
                 "--every", "30", "--out", str(tmp_path), "--no-progress"]) == 0  # fmt: skip
    assert (tmp_path / "counterfactual.csv").exists()
    assert "counterfactual.csv" in capsys.readouterr().out


def _synthetic(S=40, K=3, H=4, B=2, D=2, seed=0):
    rng = np.random.default_rng(seed)
    emu_xi = rng.normal(size=(S, K, H, B, D))
    emu_r = rng.choice([-1.0, 0.0, 0.0, 1.0], size=(S, K, H, B))
    xi0 = rng.normal(size=(S, B, D))
    return {"xi0": xi0, "emu_xi": emu_xi, "emu_r": emu_r}


def test_a_perfect_model_scores_perfectly_and_persistence_is_chance():
    d = _synthetic()
    d["mod_xi"], d["mod_r"] = d["emu_xi"].copy(), 2 * d["emu_r"]  # ranks and ties kept
    (row,) = cf.summarize(d, (3,), 3)
    assert all(row[f"xi_rmse_a{a}"] == 0 for a in range(3))
    assert row["spearman"] == pytest.approx(1.0) and row["spearman_n"] > 0
    assert row["best_model"] == 1.0 and row["best_model_decisive"] == 1.0
    # persistence picks uniformly: on decisive starts it is at most 2/3, on average ~1/3-1/2
    assert row["best_persist_decisive"] < 0.7
    R = d["emu_r"].sum(2)
    chance = np.mean([(R[s, :, b] == R[s, :, b].max()).mean() for s in range(40) for b in range(2)])
    assert row["best_persist"] == pytest.approx(chance)
    # a model with the returns reversed: rank correlation -1
    d["mod_r"] = -d["emu_r"]
    (row,) = cf.summarize(d, (3,), 3)
    assert row["spearman"] == pytest.approx(-1.0)
    assert row["best_model_decisive"] < 0.5


def test_the_in_play_errors_leave_out_the_balls_teleports():
    """Rollouts whose ball leaves play (here: start 0) are left out of the in-play errors:
    a model wrong only there is exact in play, and persistence is measured on the rest."""
    d = _synthetic(S=10)
    d["xi0"][..., 0] = 1.0
    d["emu_xi"][..., 0] = 1.0
    d["emu_xi"][0, :, 1, :, 0] = -1.0  # out of play at step 2 of start 0
    d["mod_xi"], d["mod_r"] = d["emu_xi"].copy(), d["emu_r"].copy()
    d["mod_xi"][0] += 50.0  # wrong only where the ball left play
    (row,) = cf.summarize(d, (3,), 3, in_play=lambda xi: xi[..., 0] > 0)
    for a in range(3):
        assert row[f"xi_rmse_a{a}"] > 10 and row[f"xi_rmse_inplay_a{a}"] == 0.0
        assert row[f"inplay_a{a}"] == pytest.approx(0.9)
        true_d = d["emu_xi"][1:, a, 3] - d["xi0"][1:]
        assert row[f"persist_rmse_inplay_a{a}"] == pytest.approx(np.sqrt((true_d**2).mean()))
    (early,) = cf.summarize(d, (0,), 3, in_play=lambda xi: xi[..., 0] > 0)
    assert early["inplay_a0"] == 1.0  # at k = 0 the ball has not left yet

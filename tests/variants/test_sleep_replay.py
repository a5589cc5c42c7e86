"""``model.sleep_replay``: more passes of the world model's own rule over each real game's
transitions, between the game and its dreams (issue 25's "more model updates per real step")."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from synthetic import SMALL_PONG, stopped_and_resumed

from biodream.core.config import ConfigError, resolve
from biodream.experiments import curve_stats as stats
from biodream.run import training
from biodream.run.training import build_run, train
from biodream.variants.sleep_replay import replay_model

BASE = SMALL_PONG
WEIGHTS = ("W", "W_in", "R_xi", "R_r")


def build(extra=(), games=2):
    cfg = resolve(
        "authors", [*BASE, *extra], world="pong-ram", realizations=2, games=games,
        dtype="float64",
    )  # fmt: skip
    return build_run(cfg)


def model_tensors(system) -> dict[str, torch.Tensor]:
    m = system.model
    return {**{k: getattr(m, k).clone() for k in WEIGHTS}, **m.state_tensors()}


def test_one_pass_from_the_games_start_is_the_games_own_learning():
    """Replaying a game's transitions once, from the weights and Adam state it started with,
    leaves the model exactly where the game's awake learning left it (deterministic spikes):
    the replay is the awake rule, on the same inputs and targets, nothing else."""
    awake, awake_hooks = build(["phases.n_dreams=0"])
    kept, kept_hooks = build(["phases.n_dreams=0", "model.sleep_replay=1"])
    res, _ = training.play_game(kept, kept_hooks, 0)
    training.play_game(awake, awake_hooks, 0)
    fresh, _ = build(["phases.n_dreams=0"])  # the model as the game found it
    assert not all(torch.equal(model_tensors(fresh)[k], model_tensors(awake)[k]) for k in WEIGHTS)
    replay_model(fresh, res.carry.inputs, 0)
    a, b = model_tensors(awake), model_tensors(fresh)
    assert set(a) == set(b)
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=0, atol=0, msg=k)


def test_the_replay_moves_only_the_models_weights():
    """After a game with K = 2 passes: the agent, the game's numbers and the model's dynamic
    state (v, s, ŝ, e, s̄, r*) are those of the game without replay; the model's weights are
    not (two more passes of learning)."""
    plain, plain_hooks = build(["phases.n_dreams=0"])
    slept, slept_hooks = build(["phases.n_dreams=0", "model.sleep_replay=2"])
    rp, _ = training.play_game(plain, plain_hooks, 0)
    rs, _ = training.play_game(slept, slept_hooks, 0)
    np.testing.assert_array_equal(rp.reward, rs.reward)
    np.testing.assert_array_equal(rp.model_xi_error, rs.model_xi_error)
    for k in ("W", "R_pi"):
        torch.testing.assert_close(getattr(slept.agent, k), getattr(plain.agent, k), rtol=0, atol=0)
    for name, x, y in zip(plain.model.state._fields, plain.model.state, slept.model.state,
                          strict=True):  # fmt: skip
        torch.testing.assert_close(y, x, rtol=0, atol=0, msg=name)
    torch.testing.assert_close(slept.model.r_star, plain.model.r_star, rtol=0, atol=0)
    assert not torch.equal(slept.model.W, plain.model.W)
    assert not torch.equal(slept.model.R_xi, plain.model.R_xi)
    # the next game sees the replayed model: its prediction errors differ
    rp1, _ = training.play_game(plain, plain_hooks, 1)
    rs1, _ = training.play_game(slept, slept_hooks, 1)
    assert not np.array_equal(rp1.model_xi_error, rs1.model_xi_error)


def test_a_frozen_model_learns_nothing_in_its_sleep():
    """``model.freeze_after=0``: the model never learns, in the game or in the replay."""
    frozen = ["phases.n_dreams=0", "model.freeze_after=0"]
    plain, plain_hooks = build(frozen)
    slept, slept_hooks = build([*frozen, "model.sleep_replay=3"])
    training.play_game(plain, plain_hooks, 0)
    training.play_game(slept, slept_hooks, 0)
    a, b = model_tensors(plain), model_tensors(slept)
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=0, atol=0, msg=k)


def test_a_run_with_sleep_replay_and_dreams_trains_and_resumes(tmp_path, monkeypatch):
    """Through ``train``: dreaming with a sleep replay runs, its first awake game is the run
    without it (its dream already sees the replayed model), the model's errors and weights
    differ after it, and a stopped run resumes to the same bytes (the variant holds no state
    of its own)."""
    sets = [*BASE, "phases.n_dreams=1"]
    kw = dict(world="pong-ram", realizations=2, games=3, dtype="float64", checkpoint_every=1)
    plain = resolve("authors", sets, **kw)
    cfg = resolve("authors", [*sets, "model.sleep_replay=2"], **kw)
    a = train(plain, tmp_path / "a", progress=False)
    b = train(cfg, tmp_path / "b", progress=False)
    ma, mb = (stats.load_metrics(d) for d in (a, b))
    np.testing.assert_array_equal(ma.reward[:, 0], mb.reward[:, 0])  # the game before any sleep
    ea, eb = (m.columns["model_xi_error"] for m in (ma, mb))
    np.testing.assert_array_equal(ea[:, 0], eb[:, 0])
    assert not np.array_equal(ea[:, 1:], eb[:, 1:])
    wa, wb = (load_file(str(d / "weights.safetensors")) for d in (a, b))
    assert not torch.equal(wa["model.W"], wb["model.W"])
    c = stopped_and_resumed(cfg, tmp_path / "c", monkeypatch)
    assert (b / "metrics.csv").read_bytes() == (c / "metrics.csv").read_bytes()


def test_sleep_replay_is_a_count():
    with pytest.raises(ConfigError, match="sleep_replay"):
        resolve("authors", ["model.sleep_replay=-1"])

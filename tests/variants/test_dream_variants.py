"""The dream variants of issue 15, one option at a time (float64, tiny networks).

Each option is off by default and must change what it should and nothing else: the awake
game before the first dream is untouched, the dream's own dynamics stay the same dream, and
only the agent's dream update (or what the option names) moves. The reward baseline and the
dreams' own Adam state are also replayed by the oracle (tests/core/test_oracle.py).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from synthetic import SMALL_PONG, assert_same_run, not_end, run, same, stopped_and_resumed

from biodream import variants
from biodream.core.config import ConfigError, resolve
from biodream.core.phases import Uniforms, imagine
from biodream.core.plasticity import reward_baseline
from biodream.diagnostics import dream_effect as diagnose
from biodream.run import training
from biodream.run.training import build_run, build_system, train
from biodream.variants.branch import shifted
from biodream.variants.gate import GATE_GAMES
from biodream.worlds.base import IN_PLAY

BASE = SMALL_PONG


def metrics(d: Path) -> list[dict]:
    with open(d / "metrics.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def default(tmp_path_factory):
    return run(tmp_path_factory.mktemp("default"), "default")


def test_every_variant_is_off_by_default():
    cfg = resolve("authors")
    ph = cfg.phases
    assert ph.dream_baseline is None and not ph.dream_baseline_scale
    assert not ph.dream_stop_out_of_play and not ph.dream_gate and ph.dream_branch == 0
    assert ph.replay_updates == 0
    assert not cfg.agent.dream_adam


# --------------------------------------------------------------------------- 1. baseline


def test_reward_baseline_is_the_running_trace():
    """A_t = r_t - b_{t-1}, b_t = β b_{t-1} + (1 - β) r_t, σ² likewise; live masks a step."""
    rng = np.random.default_rng(0)
    r = rng.normal(size=(30, 2))
    beta = 0.8
    b, var = torch.zeros(2, dtype=torch.float64), torch.ones(2, dtype=torch.float64)
    bb, vv = np.zeros(2), np.ones(2)
    for t in range(30):
        live = torch.tensor([True, t < 10])
        adv, b, var = reward_baseline(torch.as_tensor(r[t]), b, var, beta, True, live)
        want = (r[t] - bb) / (np.sqrt(vv) + 1e-8)
        keep = live.numpy()
        np.testing.assert_allclose(adv.numpy(), np.where(keep, want, 0.0), rtol=1e-12)
        vv = np.where(keep, beta * vv + (1 - beta) * (r[t] - bb) ** 2, vv)
        bb = np.where(keep, beta * bb + (1 - beta) * r[t], bb)
        np.testing.assert_allclose(b.numpy(), bb, rtol=1e-12)
        np.testing.assert_allclose(var.numpy(), vv, rtol=1e-12)
    adv, _, _ = reward_baseline(torch.as_tensor(r[0]), b, var, beta, False)
    np.testing.assert_allclose(adv.numpy(), r[0] - bb, rtol=1e-12)


def test_baseline_changes_the_dream_update_only(default, tmp_path):
    d_s, s = default
    d_o, o = run(tmp_path, "baseline", ["phases.dream_baseline=0.9"])
    same(s["game_0"], o["game_0"], s["game_0"])  # the game before the first dream
    same(s["dream_0"], o["dream_0"], not_end(s["dream_0"]))  # the same dream
    assert np.abs(o["dream_0"]["reward"][4:]).max() > 0  # r̂ ≠ 0, so b moves
    for k in ("agent.W.end", "agent.R_pi.end"):
        assert not np.array_equal(s["dream_0"][k], o["dream_0"][k]), k
    for k in ("model.W.end", "model.R_xi.end", "model.R_r.end"):
        np.testing.assert_array_equal(s["dream_0"][k], o["dream_0"][k])
    # b is the trace of every dream step's r̂ so far (2 dreams of 12 steps), checkpointed
    r_hat = np.concatenate([o[f"dream_{g}"]["reward"][4:] for g in (0, 1)])
    b = np.zeros(2)
    for r in r_hat:
        b = 0.9 * b + 0.1 * r
    t = load_file(str(d_o / "checkpoint" / "state.safetensors"))
    np.testing.assert_allclose(t["dream.baseline"].numpy(), b, rtol=1e-10)
    assert "dream.baseline" not in load_file(str(d_s / "checkpoint" / "state.safetensors"))


# --------------------------------------------------------------------------- 2. dream Adam


def test_dream_adam_is_a_second_adam_state(default, tmp_path):
    d_s, s = default
    d_o, o = run(tmp_path, "adam", ["agent.dream_adam=true"])
    same(s["game_0"], o["game_0"], s["game_0"])
    same(s["dream_0"], o["dream_0"], not_end(s["dream_0"]))
    assert not np.array_equal(s["dream_0"]["agent.W.end"], o["dream_0"]["agent.W.end"])
    ts = load_file(str(d_s / "checkpoint" / "state.safetensors"))
    to = load_file(str(d_o / "checkpoint" / "state.safetensors"))
    extra = set(to) - set(ts)
    assert set(ts) <= set(to)  # the existing names stay
    assert extra == {
        f"agent.dream.{p}.adam.{f}"
        for p in ("W", "R_pi")
        for f in ("exp_avg", "exp_avg_sq", "step")
    }
    # 2 games and 2 dreams: one shared state counts 4 steps, two states 2 each
    assert (ts["agent.W.adam.step"] == 4).all()
    assert (to["agent.W.adam.step"] == 2).all() and (to["agent.dream.W.adam.step"] == 2).all()


def test_dream_adam_without_dreams_changes_nothing(tmp_path):
    a, _ = run(tmp_path, "a", ["phases.n_dreams=0"], record=())
    b, _ = run(tmp_path, "b", ["phases.n_dreams=0", "agent.dream_adam=true"], record=())
    assert_same_run(a, b)


# --------------------------------------------------------------------------- 3. stop, gate


def test_in_play_is_one_table():
    assert diagnose.IN_PLAY is IN_PLAY
    f = IN_PLAY["pong-ram"]
    xi = np.array([[100, 0, 0, 100], [100, 0, 0, 8], [8, 0, 0, 100], [200, 0, 0, 100]])
    assert f(xi).tolist() == [True, False, False, False]
    assert f(torch.as_tensor(xi)).tolist() == [True, False, False, False]
    cfg = resolve("debug", ["phases.dream_stop_out_of_play=true"], world="toy-bandit")
    with pytest.raises(ConfigError, match="dream_stop_out_of_play"):
        build_run(cfg)


def test_a_stopped_dream_keeps_the_evidence_before_the_stop():
    """Realization 0 leaves play at step 5: its evidence and Σ r̂ are those of the first 5
    steps exactly; realization 1 stays in play: those of all n steps."""
    cfg = resolve(
        "debug", ["phases.dream_stop_out_of_play=true", "model.N=30"], realizations=2,
        dtype="float64",
    )  # fmt: skip
    sys, hooks = build_run(cfg)
    with torch.no_grad():  # a model that predicts something
        sys.model.R_xi.normal_(0, 5.0, generator=torch.Generator().manual_seed(1))
        sys.model.R_r.normal_(0, 1.0, generator=torch.Generator().manual_seed(2))
    xi0 = torch.tensor([[100.0, 50, 50, 100], [120, 60, 60, 90]], dtype=torch.float64)
    n = 10
    u = torch.as_tensor(np.random.default_rng(3).random((n, 2)))
    start = (sys.agent.snapshot(), sys.model.snapshot())

    def go(steps, stop):
        sys.agent.restore(start[0])
        sys.model.restore(start[1])
        ev = sys.evidence(n, hooks.value_fn)
        traj, ret = imagine(sys, hooks, xi0, ev, Uniforms(u[:steps]), dreaming=stop)
        return traj, ret, ev.total()

    traj, _, _ = go(n, False)
    out = traj[0, 5].clone()
    real = IN_PLAY["pong-ram"]
    hooks["stop"].in_play = lambda xi: real(xi) & ~(xi == out).all(-1)  # 0 leaves at 5
    _, ret, (G_rec, G_out) = go(n, True)
    _, ret5, (G5_rec, G5_out) = go(5, False)
    _, ret_n, (Gn_rec, Gn_out) = go(n, False)
    torch.testing.assert_close(ret, torch.stack([ret5[0], ret_n[1]]), rtol=1e-12, atol=0)
    torch.testing.assert_close(G_rec[0], G5_rec[0], rtol=1e-10, atol=1e-14)
    torch.testing.assert_close(G_out[0], G5_out[0], rtol=1e-10, atol=1e-14)
    torch.testing.assert_close(G_rec[1], Gn_rec[1], rtol=1e-10, atol=1e-14)
    assert not torch.allclose(G_out[0], Gn_out[0])  # the stop matters


def test_stop_out_of_play_changes_the_dream_update_only(default, tmp_path, monkeypatch):
    """The tiny dreams never have Pong's ball in play (their ball_y stays near 0), so the
    test of play is one that dream 0 of realization 0 leaves (its ball_x crosses the middle
    of its range) and realization 1 never does: the dream runs on the same, the agent's
    update changes where the ball left play only, the model's never."""
    _, s = default
    x = s["dream_0"]["xi"][:, :, 0]  # ball_x (steps + 1, B) of the default run's dream 0
    mid = (x[:, 0].min() + x[:, 0].max()) / 2
    assert x[0, 0] < mid < x[-1, 0] and x[:, 1].max() < mid  # 0 leaves "play", 1 never
    monkeypatch.setitem(IN_PLAY, "pong-ram", lambda xi: xi[..., 0] < mid)
    _, o = run(tmp_path, "stop", ["phases.dream_stop_out_of_play=true"])
    same(s["game_0"], o["game_0"], s["game_0"])
    same(s["dream_0"], o["dream_0"], not_end(s["dream_0"]))  # the dream runs on
    for k in ("agent.W.end", "agent.R_pi.end"):
        assert not np.array_equal(s["dream_0"][k][0], o["dream_0"][k][0]), k  # the stop
        np.testing.assert_array_equal(s["dream_0"][k][1], o["dream_0"][k][1])
    for k in ("model.W.end", "model.R_xi.end", "model.R_r.end"):
        np.testing.assert_array_equal(s["dream_0"][k], o["dream_0"][k])


def test_gate_is_the_recent_error_below_its_running_median():
    cfg = resolve("debug", ["phases.dream_gate=true"], realizations=3)
    hooks = variants.build(build_system(cfg))
    rng = np.random.default_rng(0)
    errs = rng.random((3, 40))
    for g in range(40):
        hooks["gate"].note(errs[:, g])
        means = [errs[:, max(0, h - GATE_GAMES + 1) : h + 1].mean(1) for h in range(g + 1)]
        want = means[-1] < np.median(np.stack(means, 1), 1)
        assert hooks["gate"].open.tolist() == want.tolist(), g


def test_gated_dreams_update_only_where_the_gate_is_open(default, tmp_path):
    """After game 0 the gate is shut (m_0 is its own median): dream 0 updates nothing. After
    game 1 it is open where the model's error fell (m_1 < median(m_0, m_1) ⇔ e_1 < e_0)."""
    _, s = default
    d, o = run(tmp_path, "gate", ["phases.dream_gate=true"])
    same(s["game_0"], o["game_0"], s["game_0"])
    same(s["dream_0"], o["dream_0"], not_end(s["dream_0"]))
    for k in ("agent.W", "agent.R_pi"):
        np.testing.assert_array_equal(o["dream_0"][k], o["dream_0"][k + ".end"])
        assert not np.array_equal(s["dream_0"][k], s["dream_0"][k + ".end"])
    e = load_file(str(d / "checkpoint" / "state.safetensors"))["dream.gate_errors"].numpy()
    rows = metrics(d)
    want = np.array([[float(r["model_xi_error"]) for r in rows if r["realization"] == str(b)]
                     for b in range(2)])  # fmt: skip
    np.testing.assert_allclose(e, want, rtol=1e-12)
    d1 = o["dream_1"]
    for b in range(2):
        moved = not np.array_equal(d1["agent.W"][b], d1["agent.W.end"][b])
        assert moved == bool(e[b, 1] < e[b, 0]), b


# --------------------------------------------------------------------------- 4. branches


def test_shifted_uniforms_follow_each_realizations_own_steps():
    u = torch.arange(2 * 5 * 3, dtype=torch.float64).view(5, 2, 3)
    got = shifted(u, torch.tensor([0, 2]))
    torch.testing.assert_close(got[:, 0], u[:, 0])
    torch.testing.assert_close(got[2:, 1], u[:3, 1])


def test_branches_without_dream_learning_touch_nothing(tmp_path):
    """Branched dreams replay and imagine only: with no dream policy gradient the run is the
    run without them (same metrics but dream_return, same weights)."""
    sets = ["agent.learn_dream=false", "phases.n_dreams=0"]
    a, _ = run(tmp_path, "a", sets, record=())
    b, _ = run(tmp_path, "b", [*sets, "phases.dream_branch=2", "phases.T_branch=5"], record=())
    ra, rb = metrics(a), metrics(b)
    skip = ("dream_return", "dream_env_steps")
    for x, y in zip(ra, rb, strict=True):
        assert {k: v for k, v in x.items() if k not in skip} == {
            k: v for k, v in y.items() if k not in skip
        }
        assert y["dream_env_steps"] == "0"  # branches never touch the real env
    assert all(r["dream_return"] == "" for r in ra) and all(r["dream_return"] for r in rb)
    wa, wb = load_file(str(a / "weights.safetensors")), load_file(str(b / "weights.safetensors"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_branched_dreams_learn_and_each_realization_is_its_own(tmp_path):
    """The first game is untouched, the agent's update after it moves, and realization 1
    alone (offset 1) gives the numbers it gives beside realization 0 (the per-realization
    branch points and replay delays do not leak across the batch)."""
    sets = ["phases.n_dreams=0", "phases.dream_branch=3", "phases.T_branch=5"]
    d2, r2 = run(tmp_path, "two", sets, games=2, record=(0,))
    d0, r0 = run(tmp_path, "none", ["phases.n_dreams=0"], games=2, record=(0,))
    same(r0["game_0"], r2["game_0"], r0["game_0"])
    w2, w0 = (load_file(str(d / "weights.safetensors")) for d in (d2, d0))
    assert not torch.equal(w2["agent.W"], w0["agent.W"])
    d1, _ = run(tmp_path, "one", sets, games=2, B=1, offset=1, record=())
    w1 = load_file(str(d1 / "weights.safetensors"))
    for k in ("agent.W", "agent.R_pi", "model.W"):
        torch.testing.assert_close(w1[k][0], w2[k][1], rtol=1e-12, atol=1e-14)
    m1 = metrics(d1)
    m2 = [r for r in metrics(d2) if r["realization"] == "1"]
    for x, y in zip(m1, m2, strict=True):
        for k in ("reward", "dream_return", "interactions"):
            assert float(x[k]) == pytest.approx(float(y[k]), rel=1e-10), k


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_models_warmup_read_once_per_game_is_the_warmup_of_each_branch(
    tmp_path, monkeypatch, dtype
):
    """Branched dreams read the model's replay of the game from one pass
    (``branch.model_warmup``): bit for bit the run that steps it again in every branch
    (metrics and weights), in float32 (the runs' dtype) and float64, with W ŝ dense or by
    its sparse recursion, and with the ceiling's emulator source."""
    from biodream.variants import branch as branch_mod

    sets = ["phases.n_dreams=0", "phases.dream_branch=3", "phases.T_branch=5"]
    cases = (
        ("model", []),
        ("sparse", ["model.rec_kernel=sparse"]),  # W ŝ by its recursion, as at N >= 256
        ("emulator", ["phases.branch_reward=emulator"]),
    )
    for name, extra in cases:
        runs = {}
        for cached in (True, False):
            monkeypatch.setattr(branch_mod, "WARMUP_CACHE", cached)
            cfg = resolve("authors", BASE + sets + extra, world="pong-ram", realizations=3,
                          games=3, dtype=dtype)  # fmt: skip
            runs[cached] = Path(train(cfg, tmp_path / f"{name}-{dtype}-{cached}", progress=False))
        a, b = runs[True], runs[False]
        assert_same_run(a, b, name)
    assert any(float(r["dream_return"]) != 0 for r in metrics(a))  # the dreams credited r


def test_the_models_warmup_is_made_again_for_other_inputs_or_weights():
    """``model_warmup`` serves a game's branches from one pass, and is made again for
    another game's inputs or after the model's weights change."""
    from biodream.variants.branch import model_warmup

    cfg = resolve("authors", [*BASE, "phases.dream_branch=1"], world="pong-ram",
                  realizations=2, games=2)  # fmt: skip
    system, hooks = build_run(cfg)
    res, _ = training.play_game(system, hooks, 0)
    inputs = res.carry.inputs
    first = model_warmup(system, inputs)
    assert model_warmup(system, inputs) is first
    S = inputs.action.shape[0]
    assert first.v.shape == (S + 1, 2, cfg.model.N)
    system.model.reset()
    for t in range(3):  # row c: the state after the first c steps
        system.model.predict(inputs.action[t], system.xi_in(inputs.xi[t]))
    assert torch.equal(system.model.state.v, first.v[3])
    again = model_warmup(system, inputs._replace(game=1))  # another game's inputs
    assert again is not first and torch.equal(again.v, first.v)
    with torch.no_grad():
        system.model.W.mul_(0.5)  # other weights: other states
    other = model_warmup(system, inputs._replace(game=1))
    assert other is not again and not torch.equal(other.v, again.v)


# --------------------------------------------------------------------------- resume


def test_resume_is_exact_with_the_variants_on(tmp_path, monkeypatch):
    """The baseline, the gate's error history and the dream Adam state go through the
    checkpoint: a run stopped after its checkpoint at 2 games and resumed equals 4 games
    straight."""
    sets = [
        "phases.dream_baseline=0.9",
        "phases.dream_baseline_scale=true",
        "phases.dream_gate=true",
        "agent.dream_adam=true",
        "phases.dream_branch=1",
        "phases.T_branch=4",
    ]
    cfg = resolve(
        "authors", BASE + sets, world="pong-ram", realizations=2, games=4, dtype="float64",
        checkpoint_every=2,
    )  # fmt: skip
    straight = Path(train(cfg, tmp_path / "s", progress=False))
    resumed = stopped_and_resumed(cfg, tmp_path / "r", monkeypatch)
    assert_same_run(straight, resumed)
    # the state went through the checkpoint (train refuses a checkpoint that lacks it)
    t = load_file(str(resumed / "checkpoint" / "state.safetensors"))
    assert {"dream.baseline", "dream.baseline_var", "dream.gate_errors"} <= set(t)


# --------------------------------------------------------------------------- control (b)


def test_replay_updates_apply_the_games_own_evidence_again(tmp_path):
    """The equal-update control: after the game's update, n more updates with the same
    (G_rec, G_out); the game itself is untouched and nothing is dreamed."""
    sets = ["phases.n_dreams=0"]

    def system(extra):
        cfg = resolve(
            "authors", BASE + sets + extra, world="pong-ram", realizations=2, games=1,
            dtype="float64",
        )  # fmt: skip
        return build_run(cfg)

    plain, plain_hooks = system([])
    replayed, replayed_hooks = system(["phases.replay_updates=2"])
    seen = []
    real_update = plain.agent.update

    def keep(G_rec, G_out, mask=None, opt=None):
        seen.append((G_rec.clone(), G_out.clone()))
        real_update(G_rec, G_out, mask=mask, opt=opt)

    plain.agent.update = keep
    res_p, ret_p = training.play_game(plain, plain_hooks, 0)
    res_r, ret_r = training.play_game(replayed, replayed_hooks, 0)
    assert ret_p is None and ret_r is None  # no dream either way
    np.testing.assert_array_equal(res_p.reward, res_r.reward)
    assert len(seen) == 1
    plain.agent.update = real_update
    for _ in range(2):
        plain.agent.update(*seen[0], opt=plain_hooks.optimizer(dream=True))
    for k in ("W", "R_pi"):
        a, b = getattr(plain.agent, k), getattr(replayed.agent, k)
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    once, once_hooks = system([])
    training.play_game(once, once_hooks, 0)
    assert not torch.equal(once.agent.W, replayed.agent.W)  # the replays moved W


def test_replay_updates_wait_for_start_learn(tmp_path):
    a, _ = run(tmp_path, "a", ["phases.n_dreams=0", "agent.start_learn=5"], record=())
    b, _ = run(
        tmp_path, "b", ["phases.n_dreams=0", "agent.start_learn=5", "phases.replay_updates=3"],
        record=(),
    )  # fmt: skip
    assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes()

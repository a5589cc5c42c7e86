"""Issue 25's ceiling dreams (``phases.branch_dynamics``, ``phases.branch_reward``): branched
dreams whose dynamics or reward come from the real emulator (float64, tiny networks, Pong
from RAM). A restored emulator replays bit for bit; with both options at ``model`` the
ceiling's branch is today's branch exactly; each option changes only what it names; the
real game is untouched; default runs keep their metrics.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from synthetic import assert_same_run, stopped_and_resumed

from biodream.core.config import resolve
from biodream.core.phases import awake
from biodream.run.directory import METRICS, metrics_columns
from biodream.run.training import build_run, train
from biodream.variants import ceiling
from biodream.variants.emulator import Emulator
from biodream.worlds import make_world

BASE = [
    "agent.start_learn=0",
    "model.N=40",
    "agent.N=40",
    "phases.T=60",
    "phases.T_startup=5",
    "phases.n_dreams=0",
    "phases.dream_branch=2",
    "phases.T_branch=8",
]
CONDITIONS = [(d, r) for d in ("model", "emulator") for r in ("model", "emulator")]


def cfg_of(sets=(), B=2, games=1):
    return resolve(
        "authors", BASE + list(sets), world="pong-ram", realizations=B, games=games,
        dtype="float64",
    )  # fmt: skip


def ceiling_sets(dyn: str, rew: str) -> list[str]:
    return [f"phases.branch_dynamics={dyn}", f"phases.branch_reward={rew}"]


def metrics(d: Path) -> list[dict]:
    with open(d / "metrics.csv") as f:
        return list(csv.DictReader(f))


def test_options_are_off_by_default():
    ph = resolve("authors").phases
    assert ph.branch_dynamics == "model" and ph.branch_reward == "model"
    assert not ceiling.uses_emulator(resolve("authors"))
    assert metrics_columns(resolve("authors")) == METRICS
    for dyn, rew in CONDITIONS[1:]:
        cfg = cfg_of(ceiling_sets(dyn, rew))
        assert ceiling.uses_emulator(cfg)
        assert metrics_columns(cfg) == (*METRICS, "dream_sim_steps")


def test_a_restored_ale_branch_replays_bit_for_bit():
    """Clone the emulator mid-game, play a branch on other actions, restore: the run goes on
    exactly as its twin that never branched (ξ, reward, end flag, RAM, screen, and the
    sticky-action RNG: the twin and the restored world agree over 200 more steps)."""
    w, twin = make_world("pong-ram", 11), make_world("pong-ram", 11)
    rng = np.random.default_rng(0)
    acts = rng.integers(0, 3, 400).tolist()
    w.reset(), twin.reset()
    for a in acts[:60]:
        assert w.step(a)[1] == twin.step(a)[1]
    saved = w.clone_state()
    for a in rng.integers(0, 3, 150).tolist():
        w.step(a)
    assert not np.array_equal(w.ram(), twin.ram())  # the branch went elsewhere
    w.restore_state(saved)
    scored = 0
    for a in acts[60:260]:
        (x, r, d), (y, s, e) = w.step(a), twin.step(a)
        np.testing.assert_array_equal(x, y)
        assert (r, d) == (s, e)
        scored += r != 0
    np.testing.assert_array_equal(w.ram(), twin.ram())
    np.testing.assert_array_equal(w.frame(), twin.frame())
    assert w.get_state() == twin.get_state()
    assert scored > 0
    # a state restores into another emulator of the same game (the tests below replay there)
    other = make_world("pong-ram", 99)
    other.restore_state(saved)
    w.restore_state(saved)
    for a in acts[60:160]:
        (x, r, d), (y, s, e) = other.step(a), w.step(a)
        np.testing.assert_array_equal(x, y)
        assert (r, d) == (s, e)
        np.testing.assert_array_equal(other.ram(), w.ram())


def test_r_star_before_is_the_models_reward_trace():
    rng = np.random.default_rng(1)
    r = torch.as_tensor(rng.choice([-1.0, 0.0, 0.0, 1.0], size=(30, 3)))
    L = torch.tensor([0, 7, 29])
    got = ceiling.r_star_before(r, L, 0.5)
    for b in range(3):
        trace = 0.0
        for s in range(int(L[b])):
            trace = 0.5 * trace + float(r[s, b])
        assert float(got[b]) == pytest.approx(trace, abs=1e-15)


@pytest.mark.parametrize(
    "extra", [[], ["phases.dream_stop_out_of_play=true", "phases.dream_baseline=0.9"]]
)
def test_with_the_models_dynamics_and_reward_it_is_todays_branch(extra):
    """With both options at model no emulator runs: ceiling.rollout is the branched dream.
    The emulator's source with neither option, stepped beside the dream on the same actions,
    leaves it the model's dream (ξ moved by Δξ̂, r̂ credited): same Σ r̂, same update."""
    (a, a_hooks), (b, b_hooks) = build_run(cfg_of(extra)), build_run(cfg_of(extra))
    assert "emulator" not in a_hooks
    b_hooks.active.append(Emulator(dynamics=False, reward=False))
    carry_a, carry_b = awake(a, a_hooks, 0).carry, awake(b, b_hooks, 0).carry
    for k in range(2):
        ret_a, sim_a = ceiling.rollout(a, a_hooks, 0, k, carry_a)
        ret_b, sim_b = ceiling.rollout(b, b_hooks, 0, k, carry_b)
        np.testing.assert_array_equal(ret_a, ret_b)
        assert not sim_a.any() and sim_b.all()  # only b stepped the emulator
    assert np.abs(ret_a).max() > 0  # r̂ ≠ 0: the reward the emulator would change is credited
    for name in ("W", "R_pi"):
        assert torch.equal(getattr(a.agent, name), getattr(b.agent, name))
    if "baseline" in a_hooks:
        assert torch.equal(a_hooks["baseline"].b, b_hooks["baseline"].b)


KS = range(6)


@pytest.fixture(scope="module")
def traces():
    """Branched dreams 0-5 (of 20 steps) after game 0 in each of the four conditions, from the same
    weights and game (no dream update, so that every k starts from the same networks):
    {(dynamics, reward): (system, [(trace, Σ credit, emulator steps) per k], game 0's carry)}."""
    out = {}
    for dyn, rew in CONDITIONS:
        sets = ["agent.learn_dream=false", "phases.T_branch=20", *ceiling_sets(dyn, rew)]
        system, hooks = build_run(cfg_of(sets))
        carry = awake(system, hooks, 0).carry
        before = [w.get_state() for w in system.worlds]
        runs = []
        for k in KS:
            tr: dict = {}
            ret, sim = ceiling.rollout(system, hooks, 0, k, carry, tr)
            assert [w.get_state() for w in system.worlds] == before  # the real game put back
            runs.append((tr, ret, sim))
        out[dyn, rew] = (system, runs, carry)
    return out


def test_each_condition_changes_only_what_it_names(traces):
    _, mm, _ = traces["model", "model"]
    for tr, _, sim in mm:
        assert sim.sum() == 0 and "xi_true" not in tr
    # every condition starts at the same real state and takes the same first action
    for (_, runs, _), k in ((v, k) for v in traces.values() for k in KS):
        tr, t0 = runs[k][0], mm[k][0]
        np.testing.assert_array_equal(tr["start"], t0["start"])
        for key in ("xi", "action", "r_hat", "dxi_hat"):
            np.testing.assert_array_equal(tr[key][0], t0[key][0], err_msg=key)
    credited = 0.0
    for dyn in ("model", "emulator"):
        _, with_m, _ = traces[dyn, "model"]
        system, with_e, carry = traces[dyn, "emulator"]
        _, rewards = carry.states
        for (tm, ret_m, _), (te, ret_e, sim_e) in zip(with_m, with_e, strict=True):
            # the reward option touches only the credit: ξ, actions and the model's
            # predictions are the same dream's
            for key in ("xi", "action", "r_hat", "dxi_hat"):
                np.testing.assert_array_equal(np.stack(tm[key]), np.stack(te[key]), err_msg=key)
            assert sim_e.sum() == system.B * system.cfg.phases.T_branch
            np.testing.assert_array_equal(np.stack(tm["credit"]), np.stack(tm["r_hat"]))
            np.testing.assert_allclose(ret_m, np.stack(tm["credit"]).sum(0), rtol=1e-12)
            np.testing.assert_allclose(ret_e, np.stack(te["credit"]).sum(0), rtol=1e-12)
            # the true credit: r*_t = 0.5 r*_t-1 + r_t of the emulator, from the game's r* at j
            L = torch.as_tensor(system.cfg.phases.T_startup + te["start"])
            r_star = ceiling.r_star_before(rewards, L, 0.5).numpy()
            for i, r in enumerate(te["r_true"]):
                r_star = 0.5 * r_star + r
                np.testing.assert_allclose(te["credit"][i], r_star, rtol=1e-12, atol=1e-15)
            credited += np.abs(np.stack(te["credit"])).sum()
            if dyn == "emulator":  # the same emulator run either way
                for key in ("xi_true", "r_true"):
                    np.testing.assert_array_equal(np.stack(tm[key]), np.stack(te[key]))
    assert credited > 0  # some true reward was credited (else the check above is empty)
    # the dynamics option: the agent reads the emulator's ξ, which is the real game's state
    # at the branch start stepped on the agent's actions (replayed in a fresh emulator)
    system, runs, carry = traces["emulator", "emulator"]
    states, _ = carry.states
    for te, _, _ in runs:
        for i in range(1, len(te["xi"])):
            np.testing.assert_array_equal(te["xi"][i], te["xi_true"][i - 1])
        for b in range(system.B):
            fresh = make_world("pong-ram", 123)
            fresh.restore_state(states[int(te["start"][b])][b])
            np.testing.assert_array_equal(te["xi"][0][b], fresh.xi)
            for i, a in enumerate(np.stack(te["action"])[:, b]):
                x, r, _ = fresh.step(int(a))
                np.testing.assert_array_equal(x, te["xi_true"][i][b])
                assert r == te["r_true"][i][b]
    # with the model's dynamics the agent reads the model's ξ, not the emulator's
    _, runs, _ = traces["model", "emulator"]
    assert not all(
        np.array_equal(np.stack(te["xi"][1:]), np.stack(te["xi_true"][:-1])) for te, _, _ in runs
    )


def test_the_real_game_is_untouched(tmp_path):
    """With no dream learning, emulator branches leave the run as the run without branches:
    the same metrics (but the dreams' columns) and weights; dream_sim_steps counts them."""
    sets = ["agent.learn_dream=false"]
    cfg_a = cfg_of([*sets, "phases.dream_branch=0"], games=3)
    cfg_b = cfg_of([*sets, *ceiling_sets("emulator", "emulator")], games=3)
    a = Path(train(cfg_a, tmp_path / "a", progress=False))
    b = Path(train(cfg_b, tmp_path / "b", progress=False))
    skip = ("dream_return", "dream_sim_steps", "dream_env_steps")
    for x, y in zip(metrics(a), metrics(b), strict=True):
        assert {k: v for k, v in x.items() if k not in skip} == {
            k: v for k, v in y.items() if k not in skip
        }
        assert int(y["dream_sim_steps"]) == 2 * 8 and y["dream_env_steps"] == "0"
    wa, wb = load_file(str(a / "weights.safetensors")), load_file(str(b / "weights.safetensors"))
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert list(metrics(a)[0]) == list(METRICS)


def test_ceiling_dreams_learn_and_resume_exactly(tmp_path, monkeypatch):
    """The emulator's dreams move the agent (not as the model's do), and a run stopped after
    its checkpoint at 2 games and resumed equals 4 games straight."""
    cfg = resolve(
        "authors", BASE + ceiling_sets("emulator", "model"), world="pong-ram", realizations=2,
        games=4, dtype="float64", checkpoint_every=2,
    )  # fmt: skip
    straight = Path(train(cfg, tmp_path / "s", progress=False))
    resumed = stopped_and_resumed(cfg, tmp_path / "r", monkeypatch)
    assert_same_run(straight, resumed)
    model_cfg = cfg.model_copy(update={"phases": cfg.phases.model_copy(
        update={"branch_dynamics": "model"})})  # fmt: skip
    m = Path(train(model_cfg, tmp_path / "m", progress=False))
    wm, wa = (load_file(str(d / "weights.safetensors")) for d in (m, straight))
    assert not torch.equal(wm["agent.W"], wa["agent.W"])

"""The DYNAP-SE follow-up's protocol as options (issue 26 §2): each option does what it names,
is off by default, and the `dynapse` preset runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from biodream.core.config import AdamConfig, ConfigError, resolve
from biodream.core.inputs import InputCode
from biodream.core.networks import RecurrentInput, sparse_positive
from biodream.core.neurons import LIFParameters, lif_init, lif_step, lif_window
from biodream.core.optimizers import BatchedAdam
from biodream.core.phases import awake, dream
from biodream.run.training import build_run, build_system

TINY = ["agent.N=24", "model.N=24", "phases.T=6", "phases.T_dream=4", "agent.start_learn=0"]


def test_the_options_are_off_by_default():
    """Every preset but dynapse keeps SPEC §2's dense Gaussian input, one step per env step,
    no logit clip, no lr decay, the [0, 1] place cells and per-realization draws."""
    for preset in ("authors", "paper"):
        c = resolve(preset)
        for mod in (c.agent, c.model):
            assert (mod.substeps, mod.in_conn) == (1, "gaussian")
        assert c.agent.logit_max is None and c.adam.drop == 1.0
        assert (c.inputs.centre_lo, c.inputs.centre_hi, c.inputs.gain) == (0.0, 1.0, 1.0)
        assert c.inputs.quantum is None and not c.inputs.shared_W_in
        assert c.phases.dream_noops == 0


def test_sparse_positive_input_weights():
    """8 contacts per neuron in parts of 1..4 on distinct sources among ξ's inputs only:
    W_in = in_w x multiplicity, positive, fixed; the model's action inputs get none."""
    c = resolve("dynapse").model
    rngs = [np.random.default_rng(b) for b in range(3)]
    W = sparse_positive(rngs, 200, 43, 3, c)
    assert W.shape == (3, 200, 43)
    assert (W[:, :, :3] == 0).all()  # no contact on the action inputs
    mult = W / c.in_w
    np.testing.assert_allclose(mult, np.round(mult))
    assert set(np.unique(np.round(mult))) <= {0, 1, 2, 3, 4}
    np.testing.assert_allclose(mult.sum(-1), 8)
    n_src = (W > 0).sum(-1)
    assert n_src.min() >= 2 and n_src.max() <= 8
    assert not np.array_equal(W[0], W[1])  # one draw per generator
    again = sparse_positive([np.random.default_rng(0)], 200, 43, 3, c)
    np.testing.assert_array_equal(W[0], again[0])  # a draw of its generator alone


def test_shared_input_draw_is_one_for_all_realizations():
    """inputs.shared_W_in: both modules' W_in are the same for every realization (and for
    any realization offset); everything else is still drawn per realization."""

    def system(shared: bool, offset: int = 0):
        cfg = resolve("dynapse", TINY + [f"inputs.shared_W_in={str(shared).lower()}"],
                      world="pong-ram", realizations=3, realization_offset=offset)  # fmt: skip
        return build_system(cfg)

    s, t, u = system(True), system(True, 5), system(False)
    for mod in ("agent", "model"):
        W = getattr(s, mod).W_in
        assert all(torch.equal(W[0], W[b]) for b in range(3))
        assert torch.equal(W, getattr(t, mod).W_in)
        assert not torch.equal(getattr(u, mod).W_in[0], getattr(u, mod).W_in[1])
    assert not torch.equal(s.agent.R_pi[0], s.agent.R_pi[1])


def test_the_window_is_k_lif_steps_and_a_count_readout():
    """lif_window equals K calls of lif_step (W ŝ = 0) bit for bit, and s̄ is filtered once
    from the window's count: s̄ ← d_ro s̄ + (1 - d_ro) n."""
    c = resolve("dynapse").agent
    p = LIFParameters.from_config(c)
    g = torch.Generator().manual_seed(0)
    st = lif_init(4, 50, p)._replace(s_bar=torch.rand(4, 50, generator=g))
    I = 40 * torch.rand(4, 50, generator=g)
    ref, n = st, torch.zeros(4, 50)
    W = torch.zeros(4, 50, 50)
    for _ in range(18):
        ref = lif_step(ref, W, I, p)
        n += ref.s
    out, count = lif_window(st, I, p, 18)
    assert torch.equal(count, n)
    for name in ("v", "s", "s_hat", "e"):
        assert torch.equal(getattr(out, name), getattr(ref, name)), name
    d = math.exp(-1 / 2.0)
    torch.testing.assert_close(out.s_bar, d * st.s_bar + (1 - d) * n)
    assert n.max() > 1  # some neurons fire several times in a window


def test_skipping_w_is_exact():
    """With w_std = lr_W = 0 the agent skips W ŝ (W = 0 for ever): the same numbers as the
    product it skips, for one step per env step and for a window of substeps."""
    for extra in ([], ["agent.substeps=3"]):
        base = TINY + ["agent.w_std=0", "agent.lr_W=0", *extra]
        out = []
        for skip in (True, False):
            sys, hooks = build_run(resolve("authors", base, world="pong-ram", realizations=2))
            assert sys.agent.rec_input is RecurrentInput.NONE
            if not skip:  # W ŝ by the product, as any other W
                sys.agent.rec_input = RecurrentInput.DENSE
            awake(sys, hooks, 0)
            out.append((sys.agent.R_pi.clone(), sys.agent.state.v.clone(), sys.agent.rate()))
        for a, b in zip(*out, strict=True):
            assert torch.equal(a, b)


def test_logits_are_clipped_above():
    """agent.logit_max: y ← min(c_y R^π s̄, logit_max) before the softmax."""
    cfg = resolve("dynapse", TINY, world="pong-ram", realizations=1)
    agent = build_system(cfg).agent
    agent.R_pi.zero_()
    agent.R_pi[0, 0] = 100.0
    agent.R_pi[0, 1] = 0.1
    agent.state = agent.state._replace(s_bar=torch.ones_like(agent.state.s_bar))
    y = torch.tensor([50.0, 5.0 * 0.1 * 24, 0.0])  # 5 x 100 x 24 clipped to 50
    torch.testing.assert_close(agent.policy()[0], torch.softmax(y, -1))


def test_adam_lr_drops_with_its_own_step_count():
    """adam.drop: step t uses lr·drop^⌊(t-1)/drop_every⌋, per realization; two realizations
    at different step counts each follow their own schedule."""
    adam = AdamConfig(drop=0.5, drop_every=2)
    theta = torch.zeros(2, 3)
    opt = BatchedAdam({"x": (theta, 0.1)}, adam)
    ref = [torch.zeros(3, requires_grad=True) for _ in range(2)]
    ref_opt = [torch.optim.Adam([r], lr=0.1, eps=1e-5, maximize=True) for r in ref]
    masks = [[True, True], [True, False], [True, True], [True, True], [True, True]]
    t = [0, 0]
    for i, m in enumerate(masks):
        g = torch.tensor([[1.0, -2.0, 0.5], [0.3, 0.2, -1.0]]) * (i + 1)
        opt.grads["x"].copy_(g)
        opt.step(torch.tensor(m))
        for b in range(2):
            if m[b]:
                t[b] += 1
                ref_opt[b].param_groups[0]["lr"] = 0.1 * 0.5 ** ((t[b] - 1) // 2)
                ref[b].grad = g[b].clone()
                ref_opt[b].step()
    for b in range(2):
        torch.testing.assert_close(theta[b], ref[b].detach())
    assert t == [5, 4]


def test_fused_adam_drop_matches_batched_adam():
    """The world model's compiled readout pass (W = 0, lr_W = 0) follows the same drop as
    torch.optim.Adam: two tiny runs with the model's kernel compiled and not agree."""
    base = TINY + ["adam.drop=0.5", "adam.drop_every=3", "agent.substeps=2", "model.substeps=2"]
    out = []
    for kernel in ("compiled", "torch"):
        cfg = resolve("dynapse", base + [f"model.kernel={kernel}"], world="pong-ram",
                      realizations=2, dtype="float64")  # fmt: skip
        sys, hooks = build_run(cfg)
        assert (sys.model.fused is not None) == (kernel == "compiled")  # both paths run
        awake(sys, hooks, 0)
        awake(sys, hooks, 1)
        out.append((sys.model.R_xi.clone(), sys.model.R_r.clone(), sys.model.W.clone()))
    for a, b in zip(*out, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)
    assert (out[0][2] == 0).all()  # W stays 0
    assert out[0][0].abs().sum() > 0  # the readout learned


def test_dream_noops_are_unseen_env_steps():
    """phases.dream_noops: the dream's real start takes that many more NOOP env steps, and
    the model is stepped on none of them (its state after the start is the reset's)."""
    steps = {}
    for n in (0, 17):
        cfg = resolve("dynapse", TINY + [f"phases.dream_noops={n}"], world="pong-ram",
                      realizations=2)  # fmt: skip
        sys, hooks = build_run(cfg)
        carry = awake(sys, hooks, 0).carry
        env = dream(sys, hooks, 0, 0, carry=carry).env_steps
        steps[n] = env
    np.testing.assert_array_equal(steps[17], steps[0] + 17)
    np.testing.assert_array_equal(steps[0], [1, 1])  # T_warmup = 0: one NOOP


def test_dream_noops_need_a_real_start():
    with pytest.raises(ConfigError, match="dream_noops"):
        resolve("paper", ["phases.dream_noops=3"])  # dream_init=random
    with pytest.raises(ConfigError, match="stochastic"):
        resolve("dynapse", ["agent.stochastic=true"])


def test_place_cells_quantized():
    """The follow-up's place cells: centres from lo to hi, peak gain, then q⌊x/q⌋."""
    c = resolve("dynapse").inputs
    code = InputCode.from_config(torch.zeros(1), torch.full((1,), 255.0), c)
    raw = torch.tensor([[-10.0], [100.0]])
    x = code(raw)
    assert x.shape == (2, 10)
    assert set(torch.unique(x).tolist()) <= {0.0, 33.0, 66.0, 99.0, 132.0}
    assert x[0, 0] == 132.0  # on the first centre: 139.6 → 4 levels of 33
    assert (x[0, 2:] == 0).all()


def test_dynapse_preset_learns_readouts_only(tmp_path):
    """A tiny run of the preset: W^A and W^M stay 0, only R^π, R^ξ, R^r move."""
    cfg = resolve("dynapse", TINY + ["phases.T_dream=5"], world="pong-ram", realizations=2)
    sys, hooks = build_run(cfg)
    R0 = sys.agent.R_pi.clone()
    for g in range(3):
        carry = awake(sys, hooks, g).carry
        sys.model.R_r.fill_(0.01)  # a dreamed reward (6-step games see none)
        dream(sys, hooks, g, 0, carry=carry)
    assert (sys.agent.W == 0).all() and (sys.model.W == 0).all()
    assert not torch.equal(sys.agent.R_pi, R0)
    assert sys.model.R_xi.abs().sum() > 0


def test_the_dynapse_panel_is_the_issues_protocol():
    """Five conditions on the dynapse preset: each differs from no dreaming only in what its
    label names; the contrasts include dreaming against the equal-updates control."""
    from biodream.experiments import scheduling
    from biodream.experiments.panels import condition_config
    from biodream.experiments.registry import PANELS

    p = PANELS["dynapse"]
    assert (p.games, p.realizations, p.world, p.paper) == (2000, 10, "pong-ram", False)
    cfg = {label: condition_config(p, label) for label in p.conditions}
    assert all(c.preset == "dynapse" for c in cfg.values())
    base = cfg["no dreaming"]
    assert base.phases.n_dreams == 0 and base.agent.lr_R_pi == 0.004
    expect = {
        "dreaming": ["phases.n_dreams: 0 -> 1"],
        "no dreaming, 1 equal update": ["phases.replay_updates: 0 -> 1"],
        "no dreaming, lr 0.002": ["agent.lr_R_pi: 0.004 -> 0.002"],
        "dreaming, lr 0.002": ["agent.lr_R_pi: 0.004 -> 0.002", "phases.n_dreams: 0 -> 1"],
    }
    for label, diff in expect.items():
        assert sorted(scheduling.config_differences(base, cfg[label])) == diff, label
    assert ("dreaming", "no dreaming, 1 equal update") in p.extra["control"]
    other = condition_config(p, "dreaming", preset="authors")  # --preset still rules
    assert other.preset == "authors"


def test_reproduce_dynapse_runs_as_a_user_would(tmp_path):
    """`biodream reproduce dynapse` at a tiny budget: every condition runs on the panel's
    preset (no --preset given) and the panel gets its figure and stats (contrasts need
    blocks from game 50)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "dynapse"
    cmd = [sys.executable, "-m", "biodream.cli", "reproduce", "dynapse", "--games", "2", "-B",
           "1", "--out", str(out), "--no-progress", "--set", "agent.N=16", "--set",
           "model.N=16", "--set", "phases.T=5", "-j", "1"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    for d in ("no-dreaming", "dreaming", "dreaming-lr-0-002"):
        cfg = json.loads((out / d / "config.json").read_text())
        assert cfg["preset"] == "dynapse" and cfg["agent"]["substeps"] == 18
        assert (out / d / "DONE").exists()
    assert (out / "stats.txt").exists() and (out / "dynapse.png").exists()

"""The core loop: exact re-orderings, determinism, batch independence, learning, records."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from biodream.core.config import resolve
from biodream.core.networks import RecurrentInput
from biodream.core.phases import awake, dream
from biodream.run.training import build_run, build_system, train

SMALL = [
    "agent.N=40",
    "model.N=40",
    "phases.T=15",
    "phases.T_startup=3",
    "phases.T_dream=8",
    "phases.T_warmup=3",
    "agent.start_learn=0",
]


def _rows(run):
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _weights(sys):
    return {n: getattr(sys.agent, n).clone() for n in ("W", "R_pi")} | {
        "M" + n: getattr(sys.model, n).clone() for n in ("W", "R_xi", "R_r")
    }


@pytest.mark.parametrize("n_fut", [0, 2])
def test_fast_agent_aggregate_equals_online_form(n_fut):
    """The one-product-per-episode agent update equals the per-step online traces (SPEC §6)."""
    out = []
    for fast in (True, False):
        cfg = resolve(
            "authors",
            SMALL + [f"phases.n_fut={n_fut}", f"agent_fast={fast}"],
            world="toy-bandit",
            realizations=3,
            games=2,
            dtype="float64",
        )
        sys, hooks = build_run(cfg)
        carry = awake(sys, hooks, 0).carry
        dream(sys, hooks, 0, 0, carry=carry)
        awake(sys, hooks, 1)
        out.append(_weights(sys))
    init = build_system(cfg)
    assert not torch.allclose(out[0]["W"], init.agent.W)  # the agent did learn
    for k in out[0]:
        torch.testing.assert_close(out[0][k], out[1][k], rtol=1e-9, atol=1e-12)


def test_same_command_same_metrics(tmp_path):
    cfg = resolve("debug", world="pong-ram", realizations=2, games=3)
    a = train(cfg, tmp_path / "a", progress=False)
    b = train(cfg, tmp_path / "b", progress=False)
    assert (a / "metrics.csv").read_text() == (b / "metrics.csv").read_text()
    assert len(_rows(a)) == 6


def test_realization_does_not_depend_on_batch(tmp_path):
    """Realization 1 gives the same numbers alone as beside realizations 0 and 2."""
    common = dict(world="toy-track", games=3, dtype="float64")
    both = train(
        resolve("authors", SMALL, realizations=3, **common), tmp_path / "b3", progress=False
    )
    alone = train(
        resolve("authors", SMALL, realizations=1, realization_offset=1, **common),
        tmp_path / "b1",
        progress=False,
    )
    r3 = [r for r in _rows(both) if r["realization"] == "1"]
    r1 = _rows(alone)
    assert len(r1) == len(r3) == 3
    for x, y in zip(r1, r3, strict=True):
        for k in ("reward", "model_xi_error", "entropy", "dream_return"):
            assert float(x[k]) == pytest.approx(float(y[k]), rel=1e-9, abs=1e-12), k


def test_realization_bitwise_alone_or_in_a_batch_float32(tmp_path):
    """In float32 on Pong, realization 1 is bitwise the same alone as in a batch of 2: metrics
    and every weight. (Without :func:`biodream.core.neurons.bmm` and ``rowwise``, a batch of one
    takes other kernels: MKL sgemm instead of sgemm_batch, and sigmoid's scalar remainder
    loop for other entries; at N = 100 the model's weights then differ after 3 games.)"""
    from safetensors.torch import load_file

    sets = SMALL + ["agent.N=100", "model.N=100"]
    common = dict(world="pong-ram", games=3, dtype="float32")
    runs = [
        train(
            resolve("authors", sets, realizations=B, realization_offset=1 - b, **common),
            tmp_path / f"b{B}",
            progress=False,
        )
        for B, b in ((2, 1), (1, 0))
    ]
    both, alone = (_rows(r) for r in runs)
    r2 = [r for r in both if r["realization"] == "1"]
    assert len(alone) == len(r2) == 3
    for x, y in zip(alone, r2, strict=True):
        assert x == y
    w2, w1 = (load_file(str(r / "weights.safetensors")) for r in runs)
    for k in w1:
        assert torch.equal(w2[k][1], w1[k][0]), k


def test_agent_learns_the_rewarded_action(tmp_path):
    """Known answer: in toy-bandit only action 1 pays; P(action 1) must rise well above 1/3."""
    cfg = resolve(
        "authors",
        [
            "agent.N=100",
            "model.N=20",
            "phases.T=20",
            "phases.T_startup=1",
            "phases.n_dreams=0",
            "agent.start_learn=0",
            "agent.lr_R_pi=0.1",
            "agent.lr_W=0.01",
            "agent.h=-2",
            "agent.tau_ro=5",
        ],
        world="toy-bandit",
        realizations=4,
        games=60,
    )
    rows = _rows(train(cfg, tmp_path / "bandit", progress=False))
    reward = lambda lo, hi: np.mean([float(r["reward"]) for r in rows if lo <= int(r["game"]) < hi])
    first, last = reward(0, 5), reward(45, 60)
    assert first < 9.0  # about 20/3 at chance
    assert last > 12.0, (first, last)


def test_model_prediction_error_falls_on_pong(tmp_path):
    cfg = resolve(
        "authors",
        [
            "agent.N=100",
            "model.N=200",
            "phases.n_dreams=0",
            "agent.start_learn=1000",
            "phases.T=40",
            "model.lr_R_xi=0.01",
        ],
        world="pong-ram",
        realizations=2,
        games=12,
    )
    rows = _rows(train(cfg, tmp_path / "pong", progress=False))
    err = lambda lo, hi: np.mean(
        [float(r["model_xi_error"]) for r in rows if lo <= int(r["game"]) < hi]
    )
    assert err(8, 12) < 0.95 * err(0, 2), (err(0, 2), err(8, 12))


def test_records_have_the_documented_shapes(tmp_path):
    cfg = resolve(
        "authors", SMALL + ["phases.n_fut=2"], world="pong-ram", realizations=2, games=2, record=[1]
    )
    run = train(cfg, tmp_path / "rec", progress=False)
    g = np.load(run / "records" / "game_1.npz")
    d = np.load(run / "records" / "dream_1.npz")
    T, B, N, D, K = 18, 2, 40, 4, 3
    for name in (
        "agent.v",
        "agent.s",
        "agent.s_hat",
        "agent.e",
        "agent.s_bar",
        "model.v",
        "model.s",
        "model.s_hat",
        "model.e",
        "model.s_bar",
    ):
        assert g[name].shape == (T, B, N), name
    assert g["agent.pi"].shape == (T, B, K)
    assert g["model.dxi_hat"].shape == (T, B, D) and g["model.r_hat"].shape == (T, B)
    assert g["xi"].shape == (T + 1, B, D)
    assert g["action"].shape == (T, B) and g["reward"].shape == (T, B)
    assert (g["action"][:3] == -1).all() and np.isnan(g["agent.v"][:3]).all()
    assert (g["action"][3:] >= 0).all() and np.isfinite(g["agent.v"][3:]).all()
    assert g["agent.W"].shape == (B, N, N) and g["model.W_in"].shape == (B, N, K + D)
    assert not np.allclose(g["model.W"], g["model.W.end"])  # the model learned
    assert g["plan.xi"].shape[1:] == (B, 3, D) and len(g["plan.t"]) == g["plan.xi"].shape[0]
    Td = 3 + 8
    assert d["agent.s"].shape == (Td, B, N) and d["xi"].shape == (Td + 1, B, D)
    assert (d["action"][:3] == -1).all() and (d["action"][3:] >= 0).all()
    # a dream moves ξ by the model's own prediction (the authors' dream: not clipped)
    assert not cfg.phases.dream_clip
    step = d["xi"][3:-1] + d["model.dxi_hat"][3:]
    np.testing.assert_allclose(d["xi"][4:], step, rtol=1e-5, atol=1e-4)


def test_weights_stay_finite_and_rates_are_sane(tmp_path):
    cfg = resolve("authors", SMALL, world="pong-ram", realizations=1, games=2)
    rows = _rows(train(cfg, tmp_path / "r", progress=False))
    for r in rows:
        assert 0 < float(r["model_rate"]) < 1
        assert 0 <= float(r["agent_rate"]) < 1
        assert -3 <= float(r["reward"]) <= 2


def test_compiled_model_kernel_equals_torch_adam():
    """The fused rank-1 Adam pass (model.kernel=compiled) gives torch.optim.Adam's numbers,
    freeze mask included, and the same checkpointable optimizer state."""
    out = {}
    for kernel in ("torch", "compiled"):
        cfg = resolve(
            "authors",
            [
                "agent.start_learn=0",
                f"model.kernel={kernel}",
                "model.N=64",
                "agent.N=32",
                "phases.T=12",
                "phases.T_startup=3",
                "model.freeze_after=20",
                "phases.n_fut=2",
            ],
            world="toy-track",
            realizations=3,
            games=3,
            dtype="float64",
        )
        sys, hooks = build_run(cfg)
        assert (sys.model.fused is not None) == (kernel == "compiled")
        for g in range(3):
            carry = awake(sys, hooks, g).carry
            dream(sys, hooks, g, 0, carry=carry)
        out[kernel] = (_weights(sys), sys.model.state_tensors())
    for k, w in out["torch"][0].items():
        torch.testing.assert_close(w, out["compiled"][0][k], rtol=1e-10, atol=1e-13)
    assert out["torch"][1].keys() == out["compiled"][1].keys()
    for k, v in out["torch"][1].items():
        torch.testing.assert_close(v, out["compiled"][1][k].to(v.dtype), rtol=1e-9, atol=1e-15)


def test_spike_input_is_the_dense_product():
    from biodream.core.neurons import spike_input

    g = torch.Generator().manual_seed(0)
    W = torch.randn(3, 50, 50, generator=g, dtype=torch.float64)
    s = (torch.rand(3, 50, generator=g) < 0.1).double()
    s[1] = 0  # a realization where nothing spiked
    want = torch.bmm(W, s.unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(spike_input(W.transpose(1, 2).contiguous(), s), want)


@pytest.mark.parametrize(
    "module, n_fut, learning",
    [("agent", 0, "auto"), ("agent", 2, "auto"), ("model", 0, "auto"), ("model", 4, "auto"),
     ("model", 4, "compiled")],
)  # fmt: skip
def test_sparse_input_equals_the_dense_product(module, n_fut, learning):
    """agent.kernel=sparse / model.rec_kernel=sparse (W ŝ by its recursion, a gather of the
    spiking neurons' columns) gives the dense product's numbers over games, dreams, plans,
    learning steps and, for the model, frozen steps (Fig 2E) where no learning pass gives W ŝ.
    ``learning=compiled``: the sparse model beside its compiled learning pass (which hands
    over W ŝ), against the dense model learning by torch.optim.Adam."""
    key = "agent.kernel" if module == "agent" else "model.rec_kernel"
    out = {}
    for kernel in ("dense", "sparse"):
        sets = [f"phases.n_fut={n_fut}", f"{key}={kernel}", f"{module}.h=2.0"]
        if module == "agent":  # the SPEC dream's random start gives rewards, so the agent learns
            sets.append("phases.dream_init=random")
        if module == "model":
            sets.append("model.freeze_after=20")
            if learning == "compiled":
                sets.append("model.kernel=" + ("compiled" if kernel == "sparse" else "torch"))
        cfg = resolve("authors", SMALL + sets, world="toy-track", realizations=3, games=3,
                      dtype="float64")  # fmt: skip
        sys, hooks = build_run(cfg)
        net = getattr(sys, module)
        assert (net.rec_input is RecurrentInput.SPARSE) == (kernel == "sparse")
        rates = []
        for g in range(3):
            carry = awake(sys, hooks, g).carry
            rates.append(float(net.state.s_bar.mean()))
            dream(sys, hooks, g, 0, carry=carry)
        assert (net.W_T is not None) == (kernel == "sparse")  # the recursion ran
        out[kernel] = _weights(sys)
    assert max(rates) > 0.01  # the module spiked: the gather had work
    name = "W" if module == "agent" else "MW"
    assert not torch.allclose(out["dense"][name], getattr(build_system(cfg), module).W)  # learned
    for k, w in out["dense"].items():
        torch.testing.assert_close(w, out["sparse"][k], rtol=1e-10, atol=1e-12)


def test_sparse_agent_input_notices_a_changed_W():
    """W changed mid-episode (here by copy_, as a checkpoint load does): the next step uses
    the dense product, not the recursion of the old W."""
    cfg = resolve("authors", SMALL + ["agent.kernel=sparse", "agent.h=2.0"], world="toy-track",
                  realizations=2, dtype="float64")  # fmt: skip
    sys = build_system(cfg)
    agent = sys.agent
    x = torch.ones(2, agent.W_in.shape[-1], dtype=torch.float64)
    for _ in range(5):
        agent.step(x)
    assert agent.state.s.sum() > 0
    agent.W.copy_(agent.W * 0.5)
    before = agent.state
    agent.step(x)
    s_hat = agent.lif.d_s * before.s_hat + (1 - agent.lif.d_s) * before.s
    want = torch.bmm(agent.W, s_hat.unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(agent.state.Ws_hat, want)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_every_tensor_on_the_configured_device_and_dtype(dtype):
    """The device/dtype path a CUDA run takes: nothing may stay behind on another device."""
    cfg = resolve(
        "authors",
        SMALL + ["phases.n_fut=2"],
        world="toy-track",
        realizations=2,
        games=1,
        dtype=dtype,
        device="cpu",
    )
    sys, hooks = build_run(cfg)
    carry = awake(sys, hooks, 0).carry
    dream(sys, hooks, 0, 0, carry=carry)
    want = getattr(torch, dtype)
    tensors = {f"agent.{k}": getattr(sys.agent, k) for k in ("W", "W_in", "R_pi", "pi")}
    tensors |= {f"model.{k}": getattr(sys.model, k) for k in ("W", "W_in", "R_xi", "R_r")}
    tensors |= {f"agent.state.{k}": v for k, v in sys.agent.state._asdict().items()}
    tensors |= {f"model.state.{k}": v for k, v in sys.model.state._asdict().items()}
    tensors |= {f"agent.{k}": v for k, v in sys.agent.state_tensors().items() if "step" not in k}
    tensors |= {f"model.{k}": v for k, v in sys.model.state_tensors().items() if "step" not in k}
    tensors |= {"xi_min": sys.xi_range.min, "xi_max": sys.xi_range.max}
    for name, t in tensors.items():
        assert t.device == torch.device(cfg.device), name
        assert t.dtype == want, (name, t.dtype)


def test_episode_end_counts_the_last_step(tmp_path):
    """CartPole ends early: the terminating step's reward and interaction still count."""
    cfg = resolve(
        "authors",
        ["agent.N=40", "model.N=40", "phases.T_startup=0", "phases.T=200", "phases.n_dreams=0"],
        world="gym:CartPole-v1",
        realizations=2,
        games=2,
        record=[0, 1],
    )
    run = train(cfg, tmp_path / "cp", progress=False)
    rows = _rows(run)
    for g in (0, 1):
        rec = np.load(run / "records" / f"game_{g}.npz")
        for b in range(2):
            row = next(r for r in rows if int(r["game"]) == g and int(r["realization"]) == b)
            steps = int(row["steps"])
            assert 0 < steps < 200  # the pole fell
            # CartPole pays +1 on every step, the terminating one included
            assert float(row["reward"]) == steps == rec["reward"][:, b].sum()


# --------------------------------------------------------------- SPEC §6b, option by option

SMALL_6B = ["agent.N=24", "model.N=24", "phases.T=12", "phases.T_startup=3", "phases.T_dream=5"]


def _run_6b(tmp_path, name, extra, games=2, record=(0,)):
    cfg = resolve(
        "authors",
        SMALL_6B + extra,
        world="pong-ram",
        realizations=2,
        games=games,
        dtype="float64",
        record=list(record),
    )
    out = train(cfg, tmp_path / name, progress=False)
    with np.load(out / "records" / "game_0.npz") as z:
        return {k: z[k] for k in z.files}


def test_authors_preset_follows_spec_6b():
    """The `authors` preset makes the authors' optimizer bookkeeping (SPEC §6b); the class
    defaults (and so configs of runs made before §6b) keep the old one."""
    a = resolve("authors")
    assert a.agent.update_every_episode and a.agent.start_learn == 51
    assert not a.model.zero_diag and a.phases.reset_noops == 1
    d = resolve("debug")
    assert not d.agent.update_every_episode and d.model.zero_diag
    assert d.phases.reset_noops is None


def test_reset_noops_shifts_only_the_start(tmp_path):
    """phases.reset_noops = 1: a real game's first ξ is the state one NOOP after the reset
    (the state the start-up's first NOOP reached before); the start-up length is the same."""
    base = ["agent.update_every_episode=false", "model.zero_diag=true"]
    r0 = _run_6b(tmp_path, "r0", base + ["phases.reset_noops=0"])
    r1 = _run_6b(tmp_path, "r1", base + ["phases.reset_noops=1"])
    np.testing.assert_array_equal(r1["xi"][0], r0["xi"][1])
    assert r1["action"].shape == r0["action"].shape
    for k in ("agent.W", "agent.W_in", "agent.R_pi", "model.W", "model.W_in"):
        np.testing.assert_array_equal(r0[k], r1[k])  # same draws: only the world's start moved


def test_model_zero_diag_changes_only_the_model_diagonal(tmp_path):
    """model.zero_diag = false: W^M is drawn and learned with its diagonal; every
    off-diagonal draw and the agent's W^A (diagonal 0) are as before."""
    base = ["agent.update_every_episode=false", "phases.reset_noops=0"]
    z = _run_6b(tmp_path, "z", base + ["model.zero_diag=true"])
    k = _run_6b(tmp_path, "k", base + ["model.zero_diag=false"])
    off = ~np.eye(24, dtype=bool)
    np.testing.assert_array_equal(z["model.W"][:, off], k["model.W"][:, off])
    assert (np.diagonal(z["model.W"], axis1=1, axis2=2) == 0).all()
    assert (np.diagonal(k["model.W"], axis1=1, axis2=2) != 0).all()
    d_end = np.diagonal(k["model.W.end"], axis1=1, axis2=2)
    assert not np.array_equal(d_end, np.diagonal(k["model.W"], axis1=1, axis2=2))  # learned
    for r in (z, k):
        assert (np.diagonal(r["agent.W.end"], axis1=1, axis2=2) == 0).all()
    np.testing.assert_array_equal(z["agent.W"], k["agent.W"])


def test_update_every_episode_steps_adam_on_every_episode(tmp_path):
    """agent.update_every_episode: Adam's step count is the number of awake games from game 1
    plus every dream (from game 0), learning or not; without it, only episodes with
    evidence count."""
    from safetensors.torch import load_file

    base = ["agent.start_learn=3", "model.zero_diag=true", "phases.reset_noops=0"]
    counts = {}
    for flag in ("true", "false"):
        out = tmp_path / flag
        cfg = resolve(
            "authors",
            SMALL_6B + base + [f"agent.update_every_episode={flag}"],
            world="pong-ram",
            realizations=1,
            games=5,
            checkpoint_every=5,
        )
        train(cfg, out, progress=False)
        ck = load_file(str(out / "checkpoint" / "state.safetensors"))
        counts[flag] = int(ck["agent.W.adam.step"].reshape(-1)[0])
    assert counts["true"] == 4 + 5  # games 1-4, one dream after each of games 0-4
    assert counts["false"] == 2 + 2  # games 3, 4 and their dreams

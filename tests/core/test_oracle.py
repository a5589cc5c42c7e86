"""End-to-end: the library's recorded games and dreams equal the numpy oracle (SPEC §2-5).

The library is run as a user would run it (``resolve`` + ``train``); its records of game 0,
dream 0 and game 1 are then replayed, realization by realization, through the independent
per-equation oracle of ``tests/oracle.py`` (which carries its own Adam states from one
episode to the next), and every per-step variable and every end weight must agree.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from oracle import NEURON_VARS, WEIGHTS, Adam, OracleState, replay_dream, replay_game
from synthetic import ORACLE_PONG

from biodream.core.config import resolve
from biodream.run.training import train
from biodream.worlds import make_world

BASE = ORACLE_PONG


RTOL, ATOL = 1e-7, 1e-9

SPEC_DREAM = [
    "phases.dream_init=random",
    "phases.dream_reset_traces=true",
    "phases.dream_reset_eligibility=false",
    "phases.dream_clip=true",
]
"""The dream of SPEC §6 (the `authors` preset dreams as SPEC §6a)."""

STEP_VARS = (
    [f"agent.{k}" for k in NEURON_VARS]
    + ["agent.pi"]
    + [f"model.{k}" for k in NEURON_VARS]
    + ["model.dxi_hat", "model.r_hat"]
)
"""Per-step record entries (T, B, ...) that the oracle recomputes."""


def run_library(tmp_path: Path, extra: list[str]) -> tuple[dict[str, Any], Path]:
    """Train 2 realizations × 2 games as a user would; returns (config dict, run dir)."""
    cfg = resolve(
        "authors",
        BASE + extra,
        world="pong-ram",
        realizations=2,
        games=2,
        dtype="float64",
        record=[0, 1],
    )
    out = train(cfg, tmp_path / "run", progress=False)
    run_dir = Path(out) if out is not None else tmp_path / "run"
    with open(run_dir / "config.json") as f:
        cfg_dict = json.load(f)
    return cfg_dict, run_dir


def load(run_dir: Path, name: str) -> dict[str, np.ndarray]:
    with np.load(run_dir / "records" / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


def first_bad_step(got: np.ndarray, want: np.ndarray) -> int | None:
    """The first step (axis 0) where two per-step arrays differ beyond tolerance."""
    bad = ~np.isclose(got, want, rtol=RTOL, atol=ATOL, equal_nan=True)
    bad = bad.reshape(bad.shape[0], -1).any(-1)
    return int(np.argmax(bad)) if bad.any() else None


def compare(rec: dict[str, np.ndarray], out: dict[str, np.ndarray], b: int, what: str) -> None:
    """Every per-step variable, then the start and the end weights of realization b.

    A failure names the FIRST step where anything diverges and every variable diverging
    there (in the SPEC's order: agent v, s, ŝ, e, s̄, π, then the model), with the values.
    """
    first: dict[str, int] = {}
    pairs = {}
    for k in STEP_VARS:
        want = out[k]
        got = np.asarray(rec[k][:, b], dtype=np.float64)
        assert got.size == want.size, f"{what} {k}: record {rec[k].shape}, oracle {want.shape}"
        got = got.reshape(want.shape)
        pairs[k] = (got, want)
        t = first_bad_step(got, want)
        if t is not None:
            first[k] = t
    if first:
        t0 = min(first.values())
        lines = []
        for k in (k for k in STEP_VARS if first.get(k) == t0):
            got, want = pairs[k][0][t0], pairs[k][1][t0]
            i = np.unravel_index(
                np.argmax(np.abs(np.nan_to_num(got - want, nan=np.inf))), got.shape
            )
            where = [int(x) for x in i]
            lines.append(f"{k}{where}: library {float(got[i])!r}, oracle {float(want[i])!r}")
        raise AssertionError(
            f"{what}, realization {b}: first divergence at step {t0} "
            f"(n_startup/warm-up steps included): " + "; ".join(lines)
        )
    for k in WEIGHTS:
        for name in (k, k + ".end"):
            want = out[name]
            got = np.asarray(rec[name][b], dtype=np.float64).reshape(want.shape)
            np.testing.assert_allclose(
                got, want, rtol=RTOL, atol=ATOL, err_msg=f"{what}, realization {b}, {name}"
            )


def check_active(rec: dict[str, np.ndarray], what: str, need_reward: bool = True) -> None:
    """The comparison is not vacuous: both modules spike, the readouts move, and (unless
    ``need_reward`` is false) some reward is non-zero, so the agent's evidence is too."""
    for mod in ("agent", "model"):
        s = rec[f"{mod}.s"]
        rate = np.nanmean(s)
        assert rate > 0.0, f"{what}: {mod} never spikes"
    assert np.abs(np.asarray(rec["model.dxi_hat"], dtype=np.float64)).max() > 0, (
        f"{what}: the model predicts nothing"
    )
    assert not need_reward or np.abs(np.asarray(rec["reward"], dtype=np.float64)).max() > 0, (
        f"{what}: every reward is 0 (the agent's evidence would be 0)"
    )


def replay_run(cfg: dict[str, Any], run_dir: Path) -> dict[str, list[dict[str, np.ndarray]]]:
    """Replay game 0 → (dream 0) → game 1 for every realization and compare; returns the
    oracle's outputs per episode (index: realization)."""
    a_cfg, ph = cfg["agent"], cfg["phases"]
    B = cfg["realizations"]
    g0, g1 = load(run_dir, "game_0"), load(run_dir, "game_1")
    every = a_cfg.get("update_every_episode", False)  # SPEC §6b.1
    has_dream = ph["n_dreams"] > 0 and (0 >= a_cfg["start_learn"] or every)
    dream_file = run_dir / "records" / "dream_0.npz"
    assert dream_file.exists() == has_dream, f"dream_0.npz exists: {dream_file.exists()}"
    d0 = load(run_dir, "dream_0") if has_dream else None

    for g in (g0, g1):
        assert int(np.asarray(g["n_startup"])) == ph["T_startup"]
        assert g["action"].shape == (ph["T_startup"] + ph["T"], B)
        assert (g["action"][: ph["T_startup"]] == -1).all()
        assert (g["action"][ph["T_startup"] :] >= 0).all()
        assert np.isnan(g["agent.v"][: ph["T_startup"]]).all()
        zero = {"agent.W": True, "model.W": cfg["model"].get("zero_diag", True)}
        for k in ("agent.W", "model.W"):  # self-connections stay 0 (SPEC §2; §6b.4)
            for name in (k, k + ".end"):
                diag = np.diagonal(g[name], axis1=-2, axis2=-1)
                assert (diag == 0).all() == zero[k], name
    check_active(g0, "game 0")
    check_active(g1, "game 1")
    # sanity: game 1 is a new game, not game 0 again
    assert not np.array_equal(g0["xi"], g1["xi"]), "game 1 replays game 0's world"
    assert not np.array_equal(g0["action"], g1["action"])

    def learn_game(g: int) -> bool:
        return a_cfg["learn_awake"] and g >= a_cfg["start_learn"]

    outs: dict[str, list] = {"game_0": [], "dream_0": [], "game_1": []}
    for b in range(B):
        state: OracleState | None = None
        out, state = replay_game(
            cfg, g0, b, state, agent_learns=learn_game(0), model_learns=True, agent_steps=False
        )
        compare(g0, out, b, "game 0")
        outs["game_0"].append(out)
        if d0 is not None:
            assert d0["action"].shape[0] == ph["T_warmup"] + ph["T_dream"]
            assert (d0["action"][: ph["T_warmup"]] == -1).all()
            assert (d0["action"][ph["T_warmup"] :] >= 0).all()
            # ξ_0 of the dream: uniform in the range observed awake, or game 0's start
            seen = (g0["xi"][:, b].min(0), g0["xi"][:, b].max(0))
            xi0 = d0["xi"][0, b]
            w = ph["T_warmup"]
            if ph["dream_init"] == "start":
                np.testing.assert_array_equal(xi0, g0["xi"][0, b])
            elif ph["dream_init"] == "real":  # real warm-up states, the agent not stepped
                assert np.isnan(d0["agent.v"][:w, b]).all()
                assert not np.isnan(d0["agent.v"][w:, b]).any()
            else:
                assert ((seen[0] <= xi0) & (xi0 <= seen[1])).all(), (xi0, seen)
            out, state = replay_dream(
                cfg,
                d0,
                b,
                state,
                agent_learns=a_cfg["learn_dream"] and 0 >= a_cfg["start_learn"],
                xi_range=seen,
                agent_steps=every,
            )
            compare(d0, out, b, "dream 0")
            w = ph["T_warmup"]
            np.testing.assert_allclose(
                d0["xi"][:, b], out["xi"], rtol=RTOL, atol=ATOL, err_msg=f"dream 0 xi, b={b}"
            )
            np.testing.assert_allclose(
                np.asarray(d0["reward"][w:, b], dtype=np.float64),
                out["reward"][w:],
                rtol=RTOL,
                atol=ATOL,
                err_msg=f"dream 0 reward (= r_hat), b={b}",
            )
            # a model that never saw a reward (frozen early) predicts r̂ = 0 in dreams
            check_active(d0, "dream 0", need_reward=bool(np.any(d0["model.R_r"][b] != 0)))
            outs["dream_0"].append(out)
        out, state = replay_game(
            cfg, g1, b, state, agent_learns=learn_game(1), model_learns=True, agent_steps=every
        )
        compare(g1, out, b, "game 1")
        outs["game_1"].append(out)
    return outs


def changed(out: dict[str, np.ndarray], k: str) -> bool:
    return not np.array_equal(out[k], out[k + ".end"])


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    """One library run of the default protocol, shared by the tests that only read it."""
    return run_library(tmp_path_factory.mktemp("default"), [])


def test_initial_weights(default_run: tuple[dict[str, Any], Path]) -> None:
    """SPEC §8 init (authors' code): W ~ N(0, 1/√N) with zero diagonal, R^π ~ N(0, 0.1),
    W_in ~ N(0, σ_in = 10), R^ξ = R^r = 0; every realization has its own draw."""
    cfg, run_dir = default_run
    g0 = load(run_dir, "game_0")
    for mod in ("agent", "model"):
        c = cfg[mod]
        W = g0[f"{mod}.W"]
        off = W[:, ~np.eye(W.shape[-1], dtype=bool)]
        assert abs(off.std() / (1 / np.sqrt(c["N"])) - 1) < 0.1, off.std()
        assert abs(off.mean()) < 5 * off.std() / np.sqrt(off.size), off.mean()
        W_in = g0[f"{mod}.W_in"]
        assert abs(W_in.std() / c["sigma_in"] - 1) < 0.15, W_in.std()
        assert not np.array_equal(W[0], W[1]) and not np.array_equal(W_in[0], W_in[1])
    assert abs(g0["agent.R_pi"].std() / cfg["agent"]["R_pi_std"] - 1) < 0.15
    assert (g0["model.R_xi"] == 0).all() and (g0["model.R_r"] == 0).all()


def test_oracle_game_dream_game(default_run: tuple[dict[str, Any], Path]) -> None:
    """Default protocol: the agent learns from games and dreams, the model from games."""
    cfg, run_dir = default_run
    outs = replay_run(cfg, run_dir)
    for b in range(cfg["realizations"]):
        for ep in ("game_0", "dream_0", "game_1"):
            assert changed(outs[ep][b], "agent.W") and changed(outs[ep][b], "agent.R_pi"), ep
        for ep in ("game_0", "game_1"):
            assert changed(outs[ep][b], "model.W") and changed(outs[ep][b], "model.R_xi"), ep
        assert not changed(outs["dream_0"][b], "model.W")
        assert np.abs(outs["dream_0"][b]["G_out"]).max() > 0, "dream accumulated nothing"


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("model", "c_rec_r", 0.45),
        ("model", "r_trace", 0.4),
        ("model", "lr_R_r", 0.0005),
        ("model", "c_a", 4.9),
        ("model", "tau_ro", 1.0),
        ("agent", "lam", 0.99),
        ("agent", "alpha_rout", 0.0),
        ("agent", "lr_W", 0.0011),
        ("agent", "c_y", 4.9),
        ("agent", "w_res", 99.0),
        ("adam", "eps", 1e-8),
        ("phases", "dream_reset_traces", True),
        ("phases", "dream_reset_eligibility", False),
        ("phases", "dream_clip", True),
    ],
)
def test_oracle_comparison_can_fail(
    default_run: tuple[dict[str, Any], Path], section: str, key: str, value: float
) -> None:
    """Not vacuous: the same records, replayed with one parameter changed, do not match."""
    cfg, run_dir = default_run
    cfg = copy.deepcopy(cfg)
    cfg[section][key] = value
    with pytest.raises(AssertionError):
        replay_run(cfg, run_dir)


@pytest.mark.parametrize(
    "extra",
    [
        ["phases.n_dreams=0"],
        ["agent.start_learn=1"],
        ["agent_fast=false"],
        ["agent.learn_awake=false", "agent.learn_dream=true"],
        ["agent.learn_awake=true", "agent.learn_dream=false"],
        SPEC_DREAM,
        SPEC_DREAM + ["agent_fast=false"],
        ["agent.learn_awake=false", "agent_fast=false"],
        ["phases.dream_baseline=0.9"],
        ["agent.dream_adam=true", "phases.dream_baseline=0.5", "phases.dream_baseline_scale=true"],
    ],
    ids=[
        "no-dreams",
        "start-learn-1",
        "online-pg",
        "dream-only-pg",
        "awake-only-pg",
        "spec-dream",
        "spec-dream-online-pg",
        "authors-dream-only-pg-online",
        "dream-baseline",
        "dream-adam-baseline-scale",
    ],
)
def test_oracle_switches(tmp_path: Path, extra: list[str]) -> None:
    """Fig 2D switch, the no-dreaming control, the agent's late start (start_learn), the
    library's online policy-gradient path (agent_fast=false) and the issue-15 dream options
    the oracle follows (the reward baseline, the dreams' own Adam state)."""
    cfg, run_dir = run_library(tmp_path, extra)
    outs = replay_run(cfg, run_dir)
    a_cfg = cfg["agent"]
    for b in range(cfg["realizations"]):
        for g, ep in enumerate(("game_0", "game_1")):
            learns = a_cfg["learn_awake"] and g >= a_cfg["start_learn"]
            assert changed(outs[ep][b], "agent.W") == learns, ep
            assert changed(outs[ep][b], "model.W"), ep
        if outs["dream_0"]:
            assert changed(outs["dream_0"][b], "agent.W") == a_cfg["learn_dream"]


SPEC_6B = ["agent.update_every_episode=true", "model.zero_diag=false", "phases.reset_noops=1"]
"""The authors' optimizer bookkeeping (SPEC §6b), on top of BASE's start_learn = 0."""


@pytest.mark.parametrize(
    "extra",
    [
        SPEC_6B + ["agent.learn_awake=false"],
        SPEC_6B + ["agent.start_learn=1"],
        SPEC_6B + ["agent.start_learn=2"],
    ],
    ids=["dream-only-pg", "learn-from-game-1", "learn-from-game-2"],
)
def test_oracle_follows_spec_6b(tmp_path: Path, extra: list[str]) -> None:
    """SPEC §6b: an update after every awake game from game 1 and after every dream, also on
    G = 0 (Adam's t advances, the weights move by its momentum); dreams from game 0; W^M
    keeps its diagonal. The oracle, told only which episodes learn and which step on G = 0,
    replays the library's records: the Adam step counts and momentum steps must agree."""
    cfg, run_dir = run_library(tmp_path, extra)
    outs = replay_run(cfg, run_dir)
    a_cfg = cfg["agent"]
    moving: list[bool] = []
    for b in range(cfg["realizations"]):
        # the model's self-connections are drawn and learned
        for ep in ("game_0", "game_1"):
            W0, W1 = outs[ep][b]["model.W"], outs[ep][b]["model.W.end"]
            assert (np.diagonal(W0) != 0).all() and not np.array_equal(
                np.diagonal(W0), np.diagonal(W1)
            ), ep
        assert not changed(outs["game_0"][b], "agent.W")  # game 0 makes no update
        assert outs["dream_0"], "dreams run from game 0"
        if not a_cfg["learn_awake"]:
            # Fig 2D: game 1 has no evidence, yet W^A moves by the dream's momentum
            assert np.abs(outs["game_1"][b]["G_rec"]).max() == 0
            moved = changed(outs["dream_0"][b], "agent.W")
            assert changed(outs["game_1"][b], "agent.W") == moved
            moving.append(moved)
        if a_cfg["start_learn"] >= 1:
            # dream 0 (before learning) is a step on G = 0 from m = 0: t advances, w stays
            assert not changed(outs["dream_0"][b], "agent.W")
            assert changed(outs["game_1"][b], "agent.W") == (a_cfg["start_learn"] == 1)
        if a_cfg["start_learn"] == 2:  # game 1 too is a zero step from m = 0
            assert not changed(outs["game_1"][b], "agent.W")
    assert a_cfg["learn_awake"] or any(moving), "no momentum step was tested"


def test_oracle_spec_6b_adam_count_can_fail(tmp_path: Path) -> None:
    """Not vacuous: replaying the SPEC §6b records without the G = 0 calls (or with the
    model's diagonal zeroed) does not match."""
    cfg, run_dir = run_library(tmp_path, SPEC_6B + ["agent.start_learn=1"])
    for key, section, value in (
        ("update_every_episode", "agent", False),
        ("zero_diag", "model", True),
    ):
        bad = copy.deepcopy(cfg)
        bad[section][key] = value
        with pytest.raises(AssertionError):
            replay_run(bad, run_dir)


@pytest.mark.parametrize("freeze_after", [30, 70])
def test_oracle_model_freeze(tmp_path: Path, freeze_after: int) -> None:
    """Fig 2E: the model learns on a step iff interactions so far < freeze_after
    (interactions = real agent steps; start-up frames count none)."""
    cfg, run_dir = run_library(tmp_path, [f"model.freeze_after={freeze_after}"])
    outs = replay_run(cfg, run_dir)
    ph = cfg["phases"]
    n0, T = ph["T_startup"], ph["T"]
    for b in range(cfg["realizations"]):
        learned = np.concatenate([outs[g][b]["model.learned"] for g in ("game_0", "game_1")])
        interactions_before = np.concatenate(
            [
                np.r_[np.zeros(n0), np.arange(T)],
                np.r_[np.full(n0, T), T + np.arange(T)],
            ]
        )
        np.testing.assert_array_equal(learned, interactions_before < freeze_after)
        assert 0 < learned.sum() < learned.size
        if freeze_after > T:  # game 1 starts with T interactions
            assert changed(outs["game_1"][b], "model.W")
        else:
            assert not changed(outs["game_1"][b], "model.W")
            assert not changed(outs["game_1"][b], "model.R_xi")


def test_oracle_adam_is_torch_adam_ascent() -> None:
    """The oracle's hand-written Adam equals torch's Adam(maximize=True), step by step."""
    rng = np.random.default_rng(0)
    w0 = rng.normal(size=(5, 6))
    hyper = {"beta1": 0.9, "beta2": 0.999, "eps": 1e-5}
    w_t = torch.tensor(w0, requires_grad=True)
    opt = torch.optim.Adam([w_t], lr=0.004, betas=(0.9, 0.999), eps=1e-5, maximize=True)
    mine, w = Adam.zeros(w0.shape, 0.004, hyper), w0.copy()
    for _ in range(7):
        g = rng.normal(size=w0.shape) * rng.choice([1e-8, 1.0, 100.0], size=w0.shape)
        w_t.grad = torch.tensor(g)
        opt.step()
        w = mine.ascend(w, g)
        np.testing.assert_allclose(w, w_t.detach().numpy(), rtol=1e-13, atol=1e-15)
    assert not np.allclose(w, w0)


def test_world_state_at_game_1_start_differs_from_game_0() -> None:
    """Game 1 is not game 0 again: after a reset Pong's RAM ξ_0 is the same fixed serve
    position, but the emulator's state (its sticky-action random stream) has moved on, so the
    same actions give another game. A fresh world of the same seed starts identically."""
    world = make_world("pong-ram", 7)
    actions = [(k // 3) % 3 for k in range(60)]
    xi0_0 = world.reset()
    state_0 = world.get_state()
    game_0 = np.array([world.step(a)[0] for a in actions])
    xi0_1 = world.reset()
    state_1 = world.get_state()
    game_1 = np.array([world.step(a)[0] for a in actions])
    np.testing.assert_array_equal(xi0_0, xi0_1)
    assert state_0 != state_1, "the world at game 1 start is the world at game 0 start"
    assert not np.array_equal(game_0, game_1)
    again = make_world("pong-ram", 7)
    again.reset()
    assert again.get_state() == state_0
    world.close()
    again.close()

"""A literal, per-equation numpy float64 oracle of SPEC §2-5 for ONE realization.

Written independently of the library (nothing of ``biodream`` is imported: only the
parameters are read from a config dict, as saved in a run's ``config.json``). It replays a
recorded awake game or dream through the SPEC's equations, in the step order of
``docs/CONTRACTS.md``, and returns every per-step variable under the record's names, so a
test can compare the library's record with it step by step. It is a test reference, not part
of the package: ``tests/core/test_oracle.py`` compares with it and ``benchmarks/oracle_speed.py``
times it.

What the oracle takes from the record (what it cannot know): the world data (ξ, the
reward, the sampled action), the start weights of the first episode replayed and the meta
(ξ offset/scale/range, delta_clip, n_startup). Everything else — membrane potentials,
traces, readouts, targets, the three model optimizers, the policy-gradient traces and the
end-of-episode agent update — it computes itself, with hand-written Adam (ascent).

Conventions: ``W[i, j]`` is the weight from j to i; a module's ``W_in`` maps its input
vector (model: ``[c_a onehot(a), ξ_in]``, actions first) to currents; ``R_r`` is kept as a
vector (N,) and reshaped to the record's shape on output.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

NOOP = 0
"""The world's NOOP action index (SPEC §7): what the model receives when the agent is idle."""

WEIGHTS = (
    "agent.W",
    "agent.W_in",
    "agent.R_pi",
    "model.W",
    "model.W_in",
    "model.R_xi",
    "model.R_r",
)
"""Weight names of a record (start of the episode; ``<name>.end`` after its update)."""

NEURON_VARS = ("v", "s", "s_hat", "e", "s_bar")
"""Per-step LIF variables recorded for each module."""


# --------------------------------------------------------------------------- Adam (ascent)


@dataclass
class Adam:
    """Adam ascent on one array, as torch's ``Adam(maximize=True)``, written out::

    m ← β1 m + (1 - β1) g;  v ← β2 v + (1 - β2) g²
    m̂ = m / (1 - β1^t);     v̂ = v / (1 - β2^t)
    w ← w + lr m̂ / (√v̂ + ε)
    """

    lr: float
    beta1: float
    beta2: float
    eps: float
    m: np.ndarray
    v: np.ndarray
    t: int = 0

    @classmethod
    def zeros(cls, shape: tuple[int, ...], lr: float, adam: dict[str, Any]) -> Adam:
        return cls(
            lr=lr,
            beta1=adam["beta1"],
            beta2=adam["beta2"],
            eps=adam["eps"],
            m=np.zeros(shape),
            v=np.zeros(shape),
        )

    def ascend(self, w: np.ndarray, g: np.ndarray) -> np.ndarray:
        """One ascent step on ``w`` along ``g``; returns the new ``w``."""
        self.t += 1
        self.m = self.beta1 * self.m + (1.0 - self.beta1) * g
        self.v = self.beta2 * self.v + (1.0 - self.beta2) * g**2
        m_hat = self.m / (1.0 - self.beta1**self.t)
        v_hat = self.v / (1.0 - self.beta2**self.t)
        return w + self.lr * m_hat / (np.sqrt(v_hat) + self.eps)


# --------------------------------------------------------------------------- state


@dataclass
class OracleState:
    """What carries over from one episode to the next: weights, optimizers, interactions.

    ``weights`` holds the seven arrays of :data:`WEIGHTS` (one realization, no batch axis,
    ``model.R_r`` as (N,)). ``adam`` holds the five optimizers: ``agent.W``, ``agent.R_pi``
    (stepped once per learning episode) and ``model.W``, ``model.R_xi``, ``model.R_r``
    (stepped once per learning awake step). ``interactions`` counts agent steps in the
    real world so far (start-up frames and dreams do not count). ``F`` holds the agent's
    traces (F_rec, F_out) at the end of the last episode, which a dream inherits when
    ``phases.dream_reset_traces`` is false (SPEC §6a.2). ``baseline`` is the reward
    baseline (b, σ²) of ``phases.dream_baseline``; with ``agent.dream_adam`` dreams step
    their own optimizers ``dream.agent.W``, ``dream.agent.R_pi`` (made at the first dream).
    """

    weights: dict[str, np.ndarray]
    adam: dict[str, Adam] = field(default_factory=dict)
    interactions: int = 0
    F: tuple[np.ndarray, np.ndarray] | None = None
    baseline: tuple[float, float] = (0.0, 1.0)

    @classmethod
    def from_record(cls, cfg: dict[str, Any], rec: dict[str, np.ndarray], b: int) -> OracleState:
        """Fresh optimizers, weights = the record's start weights of realization ``b``."""
        w = {k: np.array(rec[k][b], dtype=np.float64) for k in WEIGHTS}
        w["model.R_r"] = w["model.R_r"].reshape(-1)
        a, m, ad = cfg["agent"], cfg["model"], cfg["adam"]
        opt = {
            "agent.W": Adam.zeros(w["agent.W"].shape, a["lr_W"], ad),
            "agent.R_pi": Adam.zeros(w["agent.R_pi"].shape, a["lr_R_pi"], ad),
            "model.W": Adam.zeros(w["model.W"].shape, m["lr_W"], ad),
            "model.R_xi": Adam.zeros(w["model.R_xi"].shape, m["lr_R_xi"], ad),
            "model.R_r": Adam.zeros(w["model.R_r"].shape, m["lr_R_r"], ad),
        }
        return cls(weights=w, adam=opt, interactions=0)


# --------------------------------------------------------------------------- LIF (SPEC §2)


@dataclass(frozen=True)
class Lif:
    """Constants of one module: decays d = exp(-Δt/τ), threshold, reset, constant input."""

    d_m: float
    d_s: float
    d_ro: float
    v_th: float
    V_0: float
    h: float
    w_res: float
    dv_p: float

    @classmethod
    def from_cfg(cls, c: dict[str, Any]) -> Lif:
        if c["stochastic"]:
            raise NotImplementedError("the oracle replays deterministic spiking only")
        return cls(
            d_m=math.exp(-c["dt"] / c["tau_m"]),
            d_s=math.exp(-c["dt"] / c["tau_s"]),
            d_ro=math.exp(-c["dt"] / c["tau_ro"]),
            v_th=c["v_th"],
            V_0=c["V_0"],
            h=c["h"],
            w_res=c["w_res"],
            dv_p=c["dv_p"],
        )


def lif_reset(N: int, lif: Lif) -> dict[str, np.ndarray]:
    """Start of an episode/dream: v = V_0, s = ŝ = s̄ = 0, e = 0."""
    return {
        "v": np.full(N, lif.V_0),
        "s": np.zeros(N),
        "s_hat": np.zeros(N),
        "e": np.zeros(N),
        "s_bar": np.zeros(N),
    }


def lif_step(x: dict[str, np.ndarray], W: np.ndarray, I: np.ndarray, lif: Lif) -> dict:
    """SPEC §2, in its order: ŝ from the previous s, v with the reset by the previous s, e,
    then the new spikes s, then s̄."""
    s_hat = lif.d_s * x["s_hat"] + (1.0 - lif.d_s) * x["s"]
    v = lif.d_m * x["v"] + (1.0 - lif.d_m) * (W @ s_hat + I + lif.h) - lif.w_res * x["s"]
    e = lif.d_m * x["e"] + (1.0 - lif.d_m) * s_hat
    s = np.where(v - lif.v_th > 0.0, 1.0, 0.0)
    s_bar = lif.d_ro * x["s_bar"] + (1.0 - lif.d_ro) * s
    return {"v": v, "s": s, "s_hat": s_hat, "e": e, "s_bar": s_bar}


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def pseudo_derivative(v: np.ndarray, lif: Lif) -> np.ndarray:
    """p = σ((v - v_th)/δv_p) (1 - σ((v - v_th)/δv_p))."""
    sg = sigmoid((v - lif.v_th) / lif.dv_p)
    return sg * (1.0 - sg)


def softmax(y: np.ndarray) -> np.ndarray:
    z = np.exp(y - y.max())
    return z / z.sum()


def onehot(k: int, K: int) -> np.ndarray:
    o = np.zeros(K)
    o[k] = 1.0
    return o


def zero_diag(G: np.ndarray, zero: bool = True) -> np.ndarray:
    """G with its diagonal set to 0 (``zero`` false: G as it is, SPEC §6b.4)."""
    G = G.copy()
    if zero:
        np.fill_diagonal(G, 0.0)
    return G


# --------------------------------------------------------------------------- replay


class _Episode:
    """Shared machinery of a game and a dream replay: modules, readouts, agent traces."""

    def __init__(
        self, cfg: dict[str, Any], rec: dict[str, np.ndarray], b: int, state, inherit_F=False
    ):
        self.cfg = cfg
        self.a_cfg, self.m_cfg = cfg["agent"], cfg["model"]
        self.lif_A = Lif.from_cfg(self.a_cfg)
        self.lif_M = Lif.from_cfg(self.m_cfg)
        self.st: OracleState = (
            OracleState.from_record(cfg, rec, b) if state is None else copy.deepcopy(state)
        )
        w = self.st.weights
        self.N_A = w["agent.W"].shape[0]
        self.N_M = w["model.W"].shape[0]
        self.K = w["agent.R_pi"].shape[0]
        self.D = w["model.R_xi"].shape[0]
        assert w["model.W_in"].shape == (self.N_M, self.K + self.D)
        assert w["agent.W_in"].shape == (self.N_A, self.D)
        self.R_r_shape = rec["model.R_r"].shape[1:]

        self.xi = np.asarray(rec["xi"][:, b], dtype=np.float64)
        self.action = np.asarray(rec["action"][:, b]).astype(int)
        self.reward = np.asarray(rec["reward"][:, b], dtype=np.float64)
        self.T = self.action.shape[0]
        assert self.xi.shape == (self.T + 1, self.D)
        self.xi_offset = np.asarray(rec["world.xi_offset"], dtype=np.float64)
        self.xi_scale = np.asarray(rec["world.xi_scale"], dtype=np.float64)

        self.A = lif_reset(self.N_A, self.lif_A)
        self.M = lif_reset(self.N_M, self.lif_M)
        # SPEC §5: F reset at the start of every game (and dream, unless it inherits), G = 0.
        self.F_rec = np.zeros((self.N_A, self.N_A))
        self.F_out = np.zeros((self.K, self.N_A))
        if inherit_F and self.st.F is not None:
            self.F_rec, self.F_out = (f.copy() for f in self.st.F)
        self.G_rec = np.zeros((self.N_A, self.N_A))
        self.G_out = np.zeros((self.K, self.N_A))

        self.out: dict[str, list] = {}
        self.start = {k: v.copy() for k, v in self.st.weights.items()}

    # ---------------------------------------------------------------- pieces
    def xi_in(self, xi: np.ndarray) -> np.ndarray:
        """ξ_in = (ξ - xi_offset) / xi_scale."""
        return (xi - self.xi_offset) / self.xi_scale

    def put(self, name: str, value) -> None:
        self.out.setdefault(name, []).append(np.array(value, dtype=np.float64))

    def agent_step(self, xi: np.ndarray) -> np.ndarray:
        """Agent: I_A = W_in^A ξ_in; LIF step; π = softmax(c_y R^π s̄). Returns π."""
        w = self.st.weights
        I_A = w["agent.W_in"] @ self.xi_in(xi)
        self.A = lif_step(self.A, w["agent.W"], I_A, self.lif_A)
        y = self.a_cfg["c_y"] * (w["agent.R_pi"] @ self.A["s_bar"])
        pi = softmax(y)
        for k in NEURON_VARS:
            self.put(f"agent.{k}", self.A[k])
        self.put("agent.pi", pi)
        return pi

    def agent_idle(self) -> None:
        """Start-up frame: the agent network is not stepped; its entries are NaN."""
        for k in NEURON_VARS:
            self.put(f"agent.{k}", np.full(self.N_A, np.nan))
        self.put("agent.pi", np.full(self.K, np.nan))

    def model_step(self, a: int, xi: np.ndarray) -> tuple[np.ndarray, float]:
        """Model: I_M = W_in^M [c_a onehot(a), ξ_in]; LIF step; Δξ̂ = R^ξ s̄, r̂ = R^r s̄."""
        w = self.st.weights
        u = np.concatenate([self.m_cfg["c_a"] * onehot(a, self.K), self.xi_in(xi)])
        I_M = w["model.W_in"] @ u
        self.M = lif_step(self.M, w["model.W"], I_M, self.lif_M)
        dxi_hat = w["model.R_xi"] @ self.M["s_bar"]
        r_hat = float(w["model.R_r"] @ self.M["s_bar"])
        for k in NEURON_VARS:
            self.put(f"model.{k}", self.M[k])
        self.put("model.dxi_hat", dxi_hat)
        self.put("model.r_hat", r_hat)
        return dxi_hat, r_hat

    def agent_accumulate(self, a: int, pi: np.ndarray, r: float) -> None:
        """SPEC §5, online: δ = onehot(a) - π;
        F_rec ← λ F_rec + outer((R^πᵀ δ) ⊙ p, e);  F_out ← λ F_out + outer(δ, s̄);
        G_rec += r F_rec;  G_out += r F_out."""
        lam = self.a_cfg["lam"]
        delta = onehot(a, self.K) - pi
        p = pseudo_derivative(self.A["v"], self.lif_A)
        post = (self.st.weights["agent.R_pi"].T @ delta) * p
        self.F_rec = lam * self.F_rec + np.outer(post, self.A["e"])
        self.F_out = lam * self.F_out + np.outer(delta, self.A["s_bar"])
        self.G_rec = self.G_rec + r * self.F_rec
        self.G_out = self.G_out + r * self.F_out

    def agent_update(self, dream: bool = False, nothing: bool = False) -> None:
        """End of episode: Adam ascent on W^A (G_rec, diagonal 0) and R^π (G_out), then
        R^π += α_rout G_out. A ``dream`` with ``agent.dream_adam``: on the dream's Adam.
        ``nothing``: the episode brought no evidence, G_rec = G_out = 0 (SPEC §6b.1: the
        authors' code still makes the call; Adam's t advances, the momentum moves w)."""
        if nothing:
            self.G_rec = np.zeros_like(self.G_rec)
            self.G_out = np.zeros_like(self.G_out)
        w, opt = self.st.weights, self.st.adam
        pre = "dream." if dream and self.a_cfg.get("dream_adam", False) else ""
        for k, lr in (("agent.W", self.a_cfg["lr_W"]), ("agent.R_pi", self.a_cfg["lr_R_pi"])):
            if pre + k not in opt:
                opt[pre + k] = Adam.zeros(w[k].shape, lr, self.cfg["adam"])
        w["agent.W"] = opt[pre + "agent.W"].ascend(w["agent.W"], zero_diag(self.G_rec))
        R_pi = opt[pre + "agent.R_pi"].ascend(w["agent.R_pi"], self.G_out)
        w["agent.R_pi"] = R_pi + self.a_cfg["alpha_rout"] * self.G_out

    def finish(self) -> tuple[dict[str, np.ndarray], OracleState]:
        out = {k: np.stack(v) for k, v in self.out.items()}
        for k in WEIGHTS:
            start, end = self.start[k], self.st.weights[k]
            if k == "model.R_r":
                start, end = start.reshape(self.R_r_shape), end.reshape(self.R_r_shape)
            out[k] = start
            out[k + ".end"] = end.copy()
        out["G_rec"], out["G_out"] = self.G_rec, self.G_out
        self.st.F = (self.F_rec.copy(), self.F_out.copy())
        return out, self.st


def delta_clip_of(rec: dict[str, np.ndarray]) -> float | None:
    """The record's delta_clip (NaN: none)."""
    c = float(np.asarray(rec["world.delta_clip"]))
    return None if math.isnan(c) else c


def replay_game(
    cfg: dict[str, Any],
    rec: dict[str, np.ndarray],
    b: int,
    state: OracleState | None,
    agent_learns: bool,
    model_learns: bool,
    agent_steps: bool = False,
) -> tuple[dict[str, np.ndarray], OracleState]:
    """Replay one awake game of realization ``b`` through SPEC §2-5 (CONTRACTS.md order).

    Args:
        cfg: the run's config as a dict (``config.json``).
        rec: the game record (``records/game_<G>.npz`` loaded as a dict).
        b: the realization.
        state: weights, optimizers and interactions carried from the previous episode;
            None: start from the record's weights with fresh optimizers.
        agent_learns: whether the end-of-game agent update happens.
        model_learns: whether the model learns in this game at all; each step also
            needs ``interactions so far < model.freeze_after`` (when set).
        agent_steps: where the agent does not learn, whether the update is still made on
            G = 0 (SPEC §6b.1, ``agent.update_every_episode`` from game 1 on).

    Returns:
        Per-step arrays under the record's names (T, ...) for realization ``b``, plus
        ``model.learned`` (T,) (1: the model took an Adam step), ``model.dxi_star``,
        ``model.r_star``, the start weights and ``<name>.end``; and the new state.
    """
    ep = _Episode(cfg, rec, b, state)
    m_cfg = ep.m_cfg
    n_startup = int(np.asarray(rec["n_startup"]))
    clip = delta_clip_of(rec)
    if m_cfg["delta_clip"] is not None:
        assert clip == m_cfg["delta_clip"], (clip, m_cfg["delta_clip"])
    freeze = m_cfg["freeze_after"]

    r_star = 0.0  # SPEC §4: r* starts at 0 each game
    for t in range(ep.T):
        xi_t, xi_next, r = ep.xi[t], ep.xi[t + 1], ep.reward[t]
        a = int(ep.action[t])
        interactions_so_far = ep.st.interactions
        if t < n_startup:
            # start-up: the agent is not stepped; the model steps on NOOP
            assert a == -1, f"start-up step {t}: action {a}, expected -1"
            ep.agent_idle()
            a_model = NOOP
        else:
            assert 0 <= a < ep.K, f"step {t}: action {a}"
            pi = ep.agent_step(xi_t)
            a_model = a
        dxi_hat, r_hat = ep.model_step(a_model, xi_t)
        # (the world step is the record's: ξ_{t+1}, r_t)
        if t >= n_startup:
            ep.agent_accumulate(a, pi, r)
            ep.st.interactions += 1

        # SPEC §4 targets: Δξ* (teleports zeroed) and the reward trace r*
        dxi_star = xi_next - xi_t
        if clip is not None:
            dxi_star = np.where(np.abs(dxi_star) > clip, 0.0, dxi_star)
        r_star = m_cfg["r_trace"] * r_star + r
        ep.put("model.dxi_star", dxi_star)
        ep.put("model.r_star", r_star)

        learns = model_learns and (freeze is None or interactions_so_far < freeze)
        ep.put("model.learned", float(learns))
        if learns:
            _model_learn(ep, dxi_star - dxi_hat, r_star - r_hat)

    if agent_learns or agent_steps:
        ep.agent_update(nothing=not agent_learns)
    return ep.finish()


def _model_learn(ep: _Episode, eps_xi: np.ndarray, eps_r: float) -> None:
    """One Adam ascent step of the world-model rule (SPEC §4) with errors ε_ξ, ε_r."""
    m_cfg, w, opt = ep.m_cfg, ep.st.weights, ep.st.adam
    p = pseudo_derivative(ep.M["v"], ep.lif_M)
    e, s_bar = ep.M["e"], ep.M["s_bar"]
    G_rec = np.outer((w["model.R_xi"].T @ eps_xi) * p, e) + m_cfg["c_rec_r"] * np.outer(
        (w["model.R_r"] * eps_r) * p, e
    )
    G_xi = np.outer(eps_xi, s_bar)
    G_r = eps_r * s_bar
    zero = m_cfg.get("zero_diag", True)  # absent in runs made before SPEC §6b
    w["model.W"] = opt["model.W"].ascend(w["model.W"], zero_diag(G_rec, zero))
    w["model.R_xi"] = opt["model.R_xi"].ascend(w["model.R_xi"], G_xi)
    w["model.R_r"] = opt["model.R_r"].ascend(w["model.R_r"], G_r)


def _baseline_credit(ep: _Episode, ph: dict[str, Any], r_hat: float) -> float:
    """``phases.dream_baseline`` = β: the reward credited, r̂ - b (÷ (σ + 1e-8) with
    ``dream_baseline_scale``); then b ← β b + (1 - β) r̂, σ² ← β σ² + (1 - β)(r̂ - b_old)²."""
    beta = ph["dream_baseline"]
    b_old, var = ep.st.baseline
    adv = r_hat - b_old
    if ph.get("dream_baseline_scale", False):
        adv = adv / (np.sqrt(var) + 1e-8)
    ep.st.baseline = (
        beta * b_old + (1 - beta) * r_hat,
        beta * var + (1 - beta) * (r_hat - b_old) ** 2,
    )
    return adv


def replay_dream(
    cfg: dict[str, Any],
    rec: dict[str, np.ndarray],
    b: int,
    state: OracleState | None,
    agent_learns: bool,
    xi_range: tuple[np.ndarray, np.ndarray] | None = None,
    agent_steps: bool = False,
) -> tuple[dict[str, np.ndarray], OracleState]:
    """Replay one dream of realization ``b`` (CONTRACTS.md): the model never learns.
    ``agent_steps``: where the agent does not learn, the update is made on G = 0 (SPEC §6b.1).

    Warm-up steps (record action -1): the agent is stepped on ξ_0 but accumulates nothing,
    the model steps on (NOOP, ξ_0), ξ stays ξ_0. With ``phases.dream_init = real`` (SPEC
    §6a.1) the warm-up ξ_t are real states (the record's): the agent is not stepped, the
    model steps on (NOOP, ξ_t). Dream steps: (e ← 0 in both networks first, if
    ``dream_reset_eligibility``) the agent acts (the record's action), the model steps on
    (a, ξ_t) and predicts, ξ_{t+1} = clip(ξ_t + Δξ̂, low, high) (no clip without
    ``dream_clip``), and the agent accumulates with its reward r_t = r̂ (the oracle's own),
    its traces F starting from the last episode's (``dream_reset_traces`` false) or 0;
    with ``phases.dream_baseline`` = β it accumulates with r̂ - b instead (÷ (σ + 1e-8) with
    ``dream_baseline_scale``), then b ← β b + (1 - β) r̂, σ² ← β σ² + (1 - β)(r̂ - b_old)².

    The clip range is the record's ``world.xi_low/xi_high``; where those are NaN (the world
    has no fixed range) it is ``xi_range`` (the range observed awake), else unbounded.

    Returns the per-step arrays (as :func:`replay_game`) plus ``xi`` (T+1, D): the oracle's
    ξ_{t+1} from the record's ξ_t and its own Δξ̂, and ``reward`` (T,): r̂ on dream steps,
    NaN on warm-up steps; and the new state.
    """
    ph = cfg["phases"]
    ep = _Episode(cfg, rec, b, state, inherit_F=not ph["dream_reset_traces"])
    real_start = ph["dream_init"] == "real"
    low = np.asarray(rec["world.xi_low"], dtype=np.float64)
    high = np.asarray(rec["world.xi_high"], dtype=np.float64)
    obs_low, obs_high = (-np.inf, np.inf) if xi_range is None else xi_range
    low = np.where(np.isnan(low), obs_low, low)
    high = np.where(np.isnan(high), obs_high, high)
    xi_pred = [ep.xi[0].copy()]
    rewards = []
    for t in range(ep.T):
        xi_t = ep.xi[t]
        a = int(ep.action[t])
        if a < 0 and real_start:
            # warm-up on real states: the agent idles, the model gets NOOP, ξ is the world's
            ep.agent_idle()
            ep.model_step(NOOP, xi_t)
            xi_pred.append(ep.xi[t + 1].copy())
            rewards.append(np.nan)
            continue
        if a >= 0 and ph["dream_reset_eligibility"]:
            ep.A = {**ep.A, "e": np.zeros(ep.N_A)}
            ep.M = {**ep.M, "e": np.zeros(ep.N_M)}
        pi = ep.agent_step(xi_t)
        if a < 0:
            # warm-up: no action, the model gets NOOP, ξ stays, nothing accumulates
            ep.model_step(NOOP, xi_t)
            xi_pred.append(xi_t.copy())
            rewards.append(np.nan)
            continue
        assert a < ep.K, f"step {t}: action {a}"
        dxi_hat, r_hat = ep.model_step(a, xi_t)
        nxt = xi_t + dxi_hat
        xi_pred.append(np.clip(nxt, low, high) if ph["dream_clip"] else nxt)
        rewards.append(r_hat)
        if ph.get("dream_baseline") is None or not agent_learns:
            ep.agent_accumulate(a, pi, r_hat)
        else:
            ep.agent_accumulate(a, pi, _baseline_credit(ep, ph, r_hat))
    if agent_learns or agent_steps:
        ep.agent_update(dream=True, nothing=not agent_learns)
    out, st = ep.finish()
    out["xi"] = np.stack(xi_pred)
    out["reward"] = np.array(rewards)
    return out, st

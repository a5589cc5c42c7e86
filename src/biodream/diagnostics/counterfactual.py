"""``biodream diagnose RUN_DIR --counterfactual``: what the world model knows of the
counterfactual, on a trained run with all learning off (outputs go to
``RUN_DIR/diagnose/``; nothing of the run changes).

Over ``games`` fresh real games (new world seeds and random streams) of every realization,
from the real state ξ_t of every ``every``-th agent step t of the game (the emulator cloned
there, RNG and sticky action included; both networks driven by the game's real inputs up to
t, as a branched dream's warm-up), for each action a: take a, then follow the policy for k
more steps (k in ``ks``), once in the emulator (restored to the state at t) and once in the
model (ξ̂ ← ξ̂ + Δξ̂, clipped as the run's dreams are), with the same policy uniforms. Per k:

- ``xi_rmse_a<a>``: the model's error on the change of ξ after the 1 + k steps,
  RMS over the world variables of (ξ̂ - ξ_t) - (ξ - ξ_t), mean over starts, per action a;
  ``persist_rmse_a<a>``: the same for the persistence baseline (Δξ̂ = 0: ξ̂ = ξ_t);
  where the world has a ball-in-play test (``worlds.base.IN_PLAY``: Pong from RAM), also
  ``xi_rmse_inplay_a<a>`` / ``persist_rmse_inplay_a<a>`` over the rollouts whose ball is in
  play at the start and at every step up to 1 + k (``inplay_a<a>``: their fraction), which
  leaves out the ball's teleports between points;
- ``spearman``: the rank correlation over the K actions of the model's predicted return
  Σ r̂ with the emulator's Σ r over the same 1 + k steps, mean over the starts where both
  vary (``spearman_n`` of them; r̂ learns the trace r*, whose part carried from before t is
  the same for every action, so ranks compare); the persistence baseline predicts the
  same return for every action, so its rank correlation is undefined (not given);
- ``best_model`` / ``best_persist``: how often the model's best action (ties split evenly)
  is among the emulator's best; the persistence baseline picks uniformly (chance);
  ``decisive``: the fraction of starts where the emulator's returns are not all equal, and
  ``best_model_decisive`` / ``best_persist_decisive`` the same two on those starts only.

``counterfactual.csv`` holds one row per k; ``counterfactual.npz`` the raw rollouts (ξ, r,
actions of both, the starts' ξ). Emulator steps used: ``sim_steps`` (not agent
interactions, and not free)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import torch

from biodream import variants
from biodream.core.networks import UpdateCapture
from biodream.core.phases import ACTION, Carry, System, _u, awake
from biodream.diagnostics.dream_effect import capture_config
from biodream.diagnostics.dream_viewer import trained_system
from biodream.run.directory import RunError, read_config
from biodream.worlds.base import IN_PLAY, step_all

COUNTERFACTUAL = 6
"""Stream purpose of the counterfactual rollouts (after :mod:`biodream.core.phases`' 0-5)."""
GAME_OFFSET = 50_000
"""Game index of the first counterfactual game beyond the run's own (fresh streams)."""
KS = (1, 5, 10, 20)


def counterfactual(
    run_dir: Path,
    out: Path | None = None,
    games: int = 10,
    ks: tuple[int, ...] = KS,
    every: int = 10,
    progress: bool = True,
) -> list[Path]:
    """Run the instrument (module docstring) on ``run_dir``; returns the files written."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    if not ks or min(ks) < 0:
        raise RunError("diagnose --counterfactual: ks must be steps k >= 0")
    if every < 1 or games < 1:
        raise RunError("diagnose --counterfactual: --games and --every must be at least 1")
    # one branched dream of the emulator: the awake game keeps its inputs and emulator states
    base = capture_config(
        cfg, n_fut=0, n_dreams=0, dream_branch=1, branch_dynamics="emulator",
        branch_reward="model",
    )  # fmt: skip
    system, _ = trained_system(run_dir, base)
    hooks = variants.build(system)  # the branch's emulator: the game keeps its states
    UpdateCapture(system.agent)  # the games' updates are collected, never applied
    H = 1 + max(ks)
    from tqdm import tqdm

    bar = tqdm(total=games, unit="game", desc="counterfactual", disable=not progress)
    parts: dict[str, list[np.ndarray]] = {}
    sim_steps = 0
    for i in range(games):
        g = cfg.games + GAME_OFFSET + i
        carry = awake(system, hooks, g).carry
        got, n = _game(system, g, carry, H, every)
        sim_steps += n
        for key, v in got.items():
            parts.setdefault(key, []).append(v)
        bar.update(1)
    bar.close()
    data = {k: np.concatenate(v, axis=0) for k, v in parts.items()}  # starts first
    out = Path(out) if out else run_dir / "diagnose"
    out.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {**data, "ks": np.array(ks)}
    np.savez_compressed(out / "counterfactual.npz", **arrays)
    rows = summarize(data, ks, system.spec.n_actions, IN_PLAY.get(cfg.world))
    for r in rows:
        r["sim_steps"] = sim_steps
    path = out / "counterfactual.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return [path, out / "counterfactual.npz"]


def _game(
    system: System, game: int, carry: Carry, H: int, every: int
) -> tuple[dict[str, np.ndarray], int]:
    """The rollouts of one game (its ``carry``: inputs and emulator states): arrays with a
    leading axis of starts, then (K, H, B, ...)."""
    ph = system.cfg.phases
    agent, model = system.agent, system.model
    assert carry.inputs is not None and carry.states is not None
    xs, acts, n_agent = carry.inputs.xi, carry.inputs.action, carry.inputs.steps
    states, _ = carry.states
    K = system.spec.n_actions
    starts = list(range(0, int(n_agent.min()), every))
    saved = [w.clone_state() for w in system.worlds]
    out: dict[str, list[np.ndarray]] = {
        k: [] for k in ("xi0", "emu_xi", "emu_r", "emu_a", "mod_xi", "mod_r", "mod_a")
    }
    sim = 0
    agent.reset()
    model.reset()
    for t in range(ph.T_startup + (starts[-1] if starts else -1) + 1):
        j = t - ph.T_startup
        if j in starts:
            snap = (agent.snapshot(), model.snapshot())
            res = _rollouts(system, game, j, xs[t], states[j], snap, H, K)
            sim += res.pop("sim")
            for k, v in res.items():
                out[k].append(v)
            agent.restore(snap[0])
            model.restore(snap[1])
        xi_in = system.xi_in(xs[t])
        if j >= 0:
            agent.step(xi_in)
        model.predict(acts[t], xi_in)
    for w, st in zip(system.worlds, saved, strict=True):
        w.restore_state(st)
    return {k: np.stack(v) for k, v in out.items()}, sim


def _rollouts(system: System, game: int, j: int, xi0, states, snap, H: int, K: int) -> dict:
    """For each action a, H steps from the real ξ_t in the emulator and in the model (the
    first step's action forced to a, the others sampled with the same uniforms)."""
    agent, model = system.agent, system.model
    lo, hi = system.xi_range.clip()
    u_act = system.tensor(system.streams.uniform((H,), game, COUNTERFACTUAL, j, ACTION)).T
    u_as, u_ms = system.spike_uniforms(H, game, COUNTERFACTUAL, j)
    B = system.B
    res: dict[str, list] = {k: [] for k in ("emu_xi", "emu_r", "emu_a", "mod_xi", "mod_r", "mod_a")}
    sim = 0
    for a in range(K):
        forced = torch.full((B,), a, dtype=torch.long, device=system.device)
        # the emulator, restored to the real state at t
        agent.restore(snap[0])
        for b, w in enumerate(system.worlds):
            w.restore_state(states[b])
        xi, over = xi0.clone(), np.zeros(B, bool)
        ex, er, ea = [], [], []
        for h in range(H):
            act, _ = agent.act(system.xi_in(xi), u_act[h], _u(u_as, h))
            act = forced if h == 0 else act
            nxt, r = xi.cpu().numpy().astype(np.float64), np.zeros(B)
            run = np.flatnonzero(~over)
            a_np = act.cpu().numpy()
            ws = [system.worlds[b] for b in run]
            for i, (x, rb, done) in zip(run, step_all(ws, a_np[run].tolist()), strict=True):
                nxt[i], r[i], over[i] = x, rb, done
            sim += run.size
            xi = system.tensor(nxt)
            ex.append(nxt)
            er.append(r)
            ea.append(a_np)
        # the model, from the same networks' state and ξ_t
        agent.restore(snap[0])
        model.restore(snap[1])
        xh = xi0.clone()
        mx, mr, ma = [], [], []
        for h in range(H):
            xi_in = system.xi_in(xh)
            act, _ = agent.act(xi_in, u_act[h], _u(u_as, h))
            act = forced if h == 0 else act
            dxi, rh = model.predict(act, xi_in, _u(u_ms, h))
            xh = xh + dxi
            if system.cfg.phases.dream_clip:
                xh = torch.minimum(torch.maximum(xh, lo), hi)
            mx.append(xh.detach().cpu().double().numpy())
            mr.append(rh.detach().cpu().double().numpy())
            ma.append(act.cpu().numpy())
        for key, v in zip(res, (ex, er, ea, mx, mr, ma), strict=True):
            res[key].append(np.stack(v))
    out: dict[str, Any] = {k: np.stack(v) for k, v in res.items()}  # (K, H, B, ...)
    out["xi0"] = xi0.detach().cpu().double().numpy()
    out["sim"] = sim
    return out


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Rank correlation of two (K,) vectors (average ranks for ties); NaN where either is
    constant."""
    from scipy.stats import rankdata

    if np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    rx, ry = rankdata(x), rankdata(y)
    return float(np.corrcoef(rx, ry)[0, 1])


def _agree(pred: np.ndarray, true: np.ndarray) -> float:
    """P(a uniform pick among pred's best actions is among true's best)."""
    best_p = np.flatnonzero(pred == pred.max())
    best_t = set(np.flatnonzero(true == true.max()).tolist())
    return float(np.mean([a in best_t for a in best_p]))


def summarize(data: dict[str, np.ndarray], ks, K: int, in_play=None) -> list[dict]:
    """The rows of counterfactual.csv from the rollouts (module docstring); ``in_play``: the
    world's ball-in-play test on ξ (..., D), or None."""
    xi0 = data["xi0"]  # (S, B, D)
    emu_xi, mod_xi = data["emu_xi"], data["mod_xi"]  # (S, K, H, B, D)
    emu_r, mod_r = data["emu_r"], data["mod_r"]  # (S, K, H, B)
    S, B = xi0.shape[0], xi0.shape[1]
    rows = []
    for k in ks:
        row: dict = {"k": k, "starts": S * B}
        true_d = emu_xi[:, :, k] - xi0[:, None]  # (S, K, B, D)
        model_d = mod_xi[:, :, k] - xi0[:, None]
        for a in range(K):
            row[f"xi_rmse_a{a}"] = float(np.sqrt(((model_d[:, a] - true_d[:, a]) ** 2).mean()))
        for a in range(K):
            row[f"persist_rmse_a{a}"] = float(np.sqrt((true_d[:, a] ** 2).mean()))
        if in_play is not None:
            ok = np.asarray(in_play(xi0))[:, None] & np.asarray(in_play(emu_xi[:, :, : k + 1])).all(
                2
            )  # (S, K, B)
            for a in range(K):
                m = ok[:, a]
                err = ((model_d[:, a] - true_d[:, a]) ** 2).mean(-1)[m]
                per = (true_d[:, a] ** 2).mean(-1)[m]
                row[f"inplay_a{a}"] = float(m.mean())
                row[f"xi_rmse_inplay_a{a}"] = float(np.sqrt(err.mean())) if m.any() else np.nan
                row[f"persist_rmse_inplay_a{a}"] = float(np.sqrt(per.mean())) if m.any() else np.nan
        R = emu_r[:, :, : k + 1].sum(2)  # (S, K, B)
        Rh = mod_r[:, :, : k + 1].sum(2)
        rho, agree_m, agree_p, decisive = [], [], [], []
        for s in range(S):
            for b in range(B):
                rho.append(_spearman(Rh[s, :, b], R[s, :, b]))
                agree_m.append(_agree(Rh[s, :, b], R[s, :, b]))
                agree_p.append(_agree(np.zeros(K), R[s, :, b]))
                decisive.append(np.ptp(R[s, :, b]) > 0)
        rho_a, dec = np.array(rho), np.array(decisive)
        ok = ~np.isnan(rho_a)
        row["spearman"] = float(rho_a[ok].mean()) if ok.any() else float("nan")
        row["spearman_n"] = int(ok.sum())
        row["best_model"] = float(np.mean(agree_m))
        row["best_persist"] = float(np.mean(agree_p))
        row["decisive"] = float(dec.mean())
        am, ap = np.array(agree_m), np.array(agree_p)
        row["best_model_decisive"] = float(am[dec].mean()) if dec.any() else float("nan")
        row["best_persist_decisive"] = float(ap[dec].mean()) if dec.any() else float("nan")
        rows.append(row)
    return rows

"""``biodream diagnose RUN_DIR``: what a dream teaches, measured on a trained run with all
learning off (nothing of the run is changed; outputs go to ``RUN_DIR/diagnose/``).

Three instruments, each over ``games`` fresh real games (new world seeds and random streams)
of every realization, the weights fixed at the run's last ones:

- **model horizon** (``horizon.csv``): from real states ξ_{t0} of the game (every
  ``branch_every`` agent steps), with the model's state driven by the real game up to t0, the
  model runs open loop on the game's real actions: ξ̂_{t0+k+1} = ξ̂_{t0+k} + Δξ̂ (clipped as
  the run's dreams are), and the RMS error ξ̂_{t0+k} - ξ_{t0+k} per world variable for
  k = 1..horizon, beside the persistence baseline ξ_{t0} - ξ_{t0+k}. Also the steps the ball
  stays in play in dreams started each way (``dreams.csv``, Pong from RAM);
- **dream reward** (``dreams.csv``): per dream form, the mean and within-dream spread of r̂,
  the correlation over games of Σ r̂ with the reward of the game just played, and over branches
  of the open-loop Σ r̂ with the real Σ r that follows the same state;
- **gradient alignment** (``alignment.csv``): how the policy gradient G (of W^A and of R^π)
  that dreams of each form, and plans of each n_fut, give from the same weights points where
  real games' G does: cos(mean G_source, mean G_real) over half of the games of each source
  against the other half of the real games, per realization and averaged over realizations,
  with a bootstrap 95 % interval over games; the two halves of the real games against each
  other are the reference (the most two sets of real games of that size agree). A debiased
  estimate of the cosine of the expected updates is given beside it (see :func:`cos_boot`).
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from biodream import variants
from biodream.core.config import Config
from biodream.core.networks import UpdateCapture
from biodream.core.phases import System, awake, dream
from biodream.core.recording import NullRecorder
from biodream.core.variant import Variants
from biodream.diagnostics.dream_viewer import trained_system
from biodream.run.directory import RunError, read_config
from biodream.run.safe_io import ensure_dir, read_text, save_figure, write_text
from biodream.worlds.base import IN_PLAY

FORMS = ("random", "start", "real")
"""The dream starts compared (``phases.dream_init``)."""


def dream_forms(cfg: Config) -> dict[str, dict]:
    """The dreams compared: each start of :data:`FORMS` with the run's other dream options,
    and the run's own start with the traces F reset or carried the other way round (what
    the game's traces add to a dream, SPEC §6a.2)."""
    forms: dict[str, dict[str, Any]] = {f: {"dream_init": f} for f in FORMS}
    own, carry = cfg.phases.dream_init, not cfg.phases.dream_reset_traces
    forms[f"{own}, F {'reset' if carry else 'carried'}"] = {
        "dream_init": own,
        "dream_reset_traces": carry,
    }
    return forms


DIAGNOSE_SEED = 7919
"""Added to the run's seed: the diagnostic games are fresh, not the run's own."""


class Trace(NullRecorder):
    """A light recorder (the :class:`biodream.core.recording.NullRecorder` protocol): ξ, action,
    the step's reward (real awake, r̂ in a dream) and r̂."""

    active = True

    def __init__(self) -> None:
        self.xi: list[np.ndarray] = []
        self.action: list[np.ndarray] = []
        self.reward: list[np.ndarray] = []
        self.r_hat: list[np.ndarray] = []

    def step(self, system, xi, action, reward, pi, dxi_hat, r_hat, agent_stepped) -> None:
        self.xi.append(xi.detach().cpu().double().numpy().copy())
        a = np.full(system.B, -1) if action is None else action.cpu().numpy()
        self.action.append(a)
        self.reward.append(reward.detach().cpu().double().numpy().copy())
        self.r_hat.append(r_hat.detach().cpu().double().numpy().copy())

    def final(self, system, xi) -> None:
        self.xi.append(xi.detach().cpu().double().numpy().copy())

    def arrays(self) -> tuple[np.ndarray, ...]:
        """ξ (T + 1, B, D), action (T, B), reward (T, B), r̂ (T, B)."""
        return tuple(np.stack(x) for x in (self.xi, self.action, self.reward, self.r_hat))


def capture_config(cfg: Config, **phases) -> Config:
    """The run's config with learning off except the captured agent update."""
    return cfg.model_copy(
        update={
            "seed": cfg.seed + DIAGNOSE_SEED,
            "record": [],
            "agent": cfg.agent.model_copy(
                update={
                    "start_learn": 0,
                    "learn_awake": True,
                    "learn_dream": True,
                    "update_every_episode": False,
                }
            ),
            "model": cfg.model.model_copy(update={"freeze_after": 0}),
            # no equal-update replays: the captured update must be the one asked for
            "phases": cfg.phases.model_copy(update={"replay_updates": 0, **phases}),
        }
    )


def _flat(G: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, N·N) of G_rec and (B, K·N) of G_out, kept in bfloat16 (float32's range, 3
    significant digits: cosines to about 1e-3; 100 games of N = 500 then fit in memory)."""
    return cast(
        "tuple[torch.Tensor, torch.Tensor]",
        tuple(g.detach().reshape(g.shape[0], -1).to("cpu", torch.bfloat16) for g in G),
    )


def _f64(x, b: int) -> np.ndarray:
    """Realization b of a (games, B, P) array or tensor, as float64 numpy."""
    x = x[:, b]
    return x.to(torch.float64).numpy() if torch.is_tensor(x) else np.asarray(x, np.float64)


def _branches(
    system: System,
    xi: np.ndarray,
    action: np.ndarray,
    reward: np.ndarray,
    horizon: int,
    every: int,
    clip: bool,
):
    """Open-loop model rollouts from real states of one game (see the module docstring).

    Returns errors (n_branches, horizon, B, D), persistence errors (same), Σ r̂ and the real
    Σ r over each branch (n_branches, B)."""
    model, n0 = system.model, system.cfg.phases.T_startup
    lo, hi = system.xi_range.clip()
    model.reset()
    T = action.shape[0]
    starts = [t for t in range(n0, T - horizon + 1) if (t - n0) % every == 0]
    err, base, r_sum, r_real = [], [], [], []
    for t in range(T):
        if t in starts:
            snap = model.snapshot()
            xh = system.tensor(xi[t])
            e_b, rs = [], torch.zeros(system.B, dtype=system.dtype)
            for k in range(horizon):
                a = torch.as_tensor(action[t + k], device=system.device)
                dxi, rh = model.predict(a, system.xi_in(xh))
                xh = xh + dxi
                if clip:
                    xh = torch.minimum(torch.maximum(xh, lo), hi)
                e_b.append(xh.cpu().double().numpy() - xi[t + k + 1])
                rs += rh.cpu()
            err.append(np.stack(e_b))
            base.append(xi[t][None] - xi[t + 1 : t + horizon + 1])
            r_sum.append(rs.double().numpy())
            r_real.append(reward[t : t + horizon].sum(0))
            model.restore(snap)
        a = torch.as_tensor(np.maximum(action[t], 0), device=system.device)
        model.predict(a, system.xi_in(system.tensor(xi[t])))
    return np.stack(err), np.stack(base), np.stack(r_sum), np.stack(r_real)


def _corr(x: np.ndarray, y: np.ndarray) -> float:
    """Pearson correlation along axis 0 per realization, averaged (NaN where constant)."""
    out = []
    for b in range(x.shape[1]):
        if np.std(x[:, b]) > 0 and np.std(y[:, b]) > 0:
            out.append(np.corrcoef(x[:, b], y[:, b])[0, 1])
    return float(np.mean(out)) if out else math.nan


def cos_boot(A: np.ndarray, Bm: np.ndarray, n_boot: int, rng: np.random.Generator):
    """Alignment of two sets of updates, (games, B, P) each, per realization then averaged
    over realizations, with bootstrap 95 % intervals resampling the games of A and of B.

    ``plain``: cos(mean A, mean B). Noise biases it toward 0 (|mean|² holds tr Σ / n), alike
    for every pair of sets of the same sizes and noise, so rows compare at matched sizes.
    ``debiased``: an estimate of cos(μ_A, μ_B) whose norms are the unbiased U-statistics
    |μ|² ≈ Σ_{i≠j} a_i·a_j / (n(n-1)) (pairs of distinct games; in a bootstrap sample, of
    distinct original games); mean A · mean B is unbiased as it is. Undefined (NaN) where
    noise swamps a mean (U ≤ 0); averaged over the realizations where it is defined.
    Returns a dict: plain, plain_low, plain_high, debiased, debiased_low, debiased_high,
    resolved (realizations with a debiased value), per_realization (plain)."""
    nA, nB = A.shape[0], Bm.shape[0]
    wa = rng.multinomial(nA, np.full(nA, 1 / nA), size=n_boot).astype(np.float64)
    wb = rng.multinomial(nB, np.full(nB, 1 / nB), size=n_boot).astype(np.float64)
    wa, wb = np.vstack([np.ones(nA), wa]), np.vstack([np.ones(nB), wb])  # row 0: the data
    R = A.shape[1]
    plain, deb = np.zeros((n_boot + 1, R)), np.zeros((n_boot + 1, R))

    def quad(w, M):
        return np.einsum("ki,ij,kj->k", w, M, w)

    for b in range(R):
        X, Y = _f64(A, b), _f64(Bm, b)
        AA, BB, AB = X @ X.T, Y @ Y.T, X @ Y.T
        num = np.einsum("ki,ij,kj->k", wa, AB, wb)
        with np.errstate(invalid="ignore", divide="ignore"):
            den = np.sqrt(quad(wa, AA) * quad(wb, BB))
            plain[:, b] = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
            ua = (quad(wa, AA) - (wa**2) @ np.diag(AA)) / (nA**2 - (wa**2).sum(1))
            ub = (quad(wb, BB) - (wb**2) @ np.diag(BB)) / (nB**2 - (wb**2).sum(1))
            ok = (ua > 0) & (ub > 0)
            c = num / (nA * nB) / np.sqrt(np.where(ok, ua * ub, 1.0))
            deb[:, b] = np.where(ok, c, np.nan)
    ok0 = ~np.isnan(deb[0])
    out = {"resolved": int(ok0.sum()), "per_realization": [float(x) for x in plain[0]]}
    for name, v in (("plain", plain), ("debiased", deb[:, ok0])):
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            # a row of NaN only (no resolved realization) has no mean: NaN, said in the csv
            warnings.simplefilter("ignore", RuntimeWarning)
            m = np.nanmean(v, 1) if v.shape[1] else np.full(n_boot + 1, np.nan)
        out[name] = float(m[0])
        boots = m[1:][~np.isnan(m[1:])]
        lo, hi = np.percentile(boots, [2.5, 97.5]) if len(boots) else (math.nan, math.nan)
        out[f"{name}_low"], out[f"{name}_high"] = float(lo), float(hi)
    return out


def diagnose(
    run_dir: Path,
    out: Path | None = None,
    games: int = 100,
    horizon: int = 50,
    branch_every: int = 10,
    plans: tuple[int, ...] = (1, 4, 8),
    n_boot: int = 1000,
    progress: bool = True,
) -> list[Path]:
    """Run the three instruments on ``run_dir``; returns the files written."""
    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    _check(cfg, games, horizon, plans)
    # the games keep their traces F for the dreams that carry them (the game is untouched)
    base = capture_config(cfg, n_fut=0, n_dreams=1, dream_reset_traces=False)
    system, source = trained_system(run_dir, base)
    hooks = variants.build(system)  # base's variants, under every view of the system
    capture = UpdateCapture(system.agent)
    bar = _bar(games + len(plans) * (games // 2), progress)
    got = _games(system, hooks, capture, cfg, games, horizon, branch_every, bar)
    G_plan = {n_fut: _plans(system, hooks, capture, cfg, n_fut, games, bar) for n_fut in plans}
    bar.close()
    root = Path(out) if out else run_dir
    out = ensure_dir(Path(out) if out else run_dir / "diagnose", root)
    rng = np.random.default_rng(0)
    paths = [
        _write_horizon(out, cfg, system, np.concatenate(got.errs), np.concatenate(got.bases)),
        _write_dreams(
            out,
            got.dream_stats,
            np.stack(got.real_reward),
            np.concatenate(got.r_hat_sum),
            np.concatenate(got.r_real_sum),
            horizon,
        ),
        _write_alignment(out, got.G_real, got.G_dream, G_plan, n_boot, rng),
    ]
    paths.append(diagnose_figure(out, cfg, source))
    return paths


def _check(cfg: Config, games: int, horizon: int, plans: tuple[int, ...]) -> None:
    """Refuse what the instruments cannot measure (one line naming the option)."""
    if games < 2:
        raise RunError("diagnose: --games must be at least 2 (correlations, split halves)")
    if horizon < 1 or horizon > cfg.phases.T:
        raise RunError(f"diagnose: --horizon must be in 1..{cfg.phases.T} (agent steps per game)")
    for n in plans:
        if (cfg.phases.T - 1) // (2 * n) < 1:
            raise RunError(
                f"diagnose: a game of T={cfg.phases.T} steps holds no plan of n_fut={n} "
                "(it plans every 2 n_fut steps); choose smaller --plans"
            )


class _Gathered:
    """What the real games and their dreams of :func:`diagnose` give, per game."""

    def __init__(self, forms: dict[str, dict]):
        self.G_real: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.G_dream: dict[str, list[tuple[torch.Tensor, torch.Tensor]]] = {f: [] for f in forms}
        self.real_reward: list[np.ndarray] = []
        self.errs: list[np.ndarray] = []
        self.bases: list[np.ndarray] = []
        self.r_hat_sum: list[np.ndarray] = []
        self.r_real_sum: list[np.ndarray] = []
        self.dream_stats: dict[str, dict[str, list[Any]]] = {
            f: {"ret": [], "mean": [], "spread": [], "in_play": []} for f in forms
        }


def _games(system: System, hooks: Variants, capture: UpdateCapture, cfg: Config, games: int,
           horizon: int, branch_every: int, bar) -> _Gathered:  # fmt: skip
    """The fresh real games (random streams beyond the run's own games), each with its model
    horizon and one dream of every form from the game's weights and traces F."""
    forms = dream_forms(cfg)
    got = _Gathered(forms)
    for i in range(games):
        g = cfg.games + i
        tr = Trace()
        capture.G.clear()
        res = awake(system, hooks, g, tr)
        got.G_real.append(_flat(capture.G[-1]))
        got.real_reward.append(res.reward)
        xi, action, reward, _ = tr.arrays()
        e, bl, rs, rr = _branches(system, xi, action, reward, horizon, branch_every,
                                  cfg.phases.dream_clip)  # fmt: skip
        got.errs.append(e)
        got.bases.append(bl)
        got.r_hat_sum.append(rs)
        got.r_real_sum.append(rr)
        for form, options in forms.items():
            view = system.with_cfg(capture_config(cfg, n_fut=0, **options))
            _dream_form(view, hooks, capture, g, res, got, form, i < games // 2)
        bar.update(1)
    return got


def _dream_form(view: System, hooks: Variants, capture: UpdateCapture, g: int, res,
                got: _Gathered, form: str, align: bool) -> None:  # fmt: skip
    """One dream of ``form`` after game ``g`` (``res``: the game's result and carry); with
    ``align``, its update joins the alignment's (half of the games, against the other half)."""
    in_play = IN_PLAY.get(view.cfg.world)
    dtr = Trace()
    capture.G.clear()
    ret = dream(view, hooks, g, 0, dtr, carry=res.carry).ret  # each form from the game's F
    if align:
        got.G_dream[form].append(_flat(capture.G[-1]))
    dxi, _, _, r_hat = dtr.arrays()
    w = view.cfg.phases.T_warmup
    st = got.dream_stats[form]
    st["ret"].append(ret)
    st["mean"].append(r_hat[w:].mean(0))
    st["spread"].append(r_hat[w:].std(0))
    if in_play is not None:
        st["in_play"].append(in_play(dxi[w:]).sum(0))


def _plans(
    system: System, hooks: Variants, capture: UpdateCapture, cfg: Config, n_fut: int, games: int,
    bar,
):  # fmt: skip
    """The policy gradients of the plans of horizon ``n_fut`` alone, over half as many fresh
    games (awake learning off)."""
    pcfg = capture_config(cfg, n_fut=n_fut, n_dreams=0)
    pcfg = pcfg.model_copy(update={"agent": pcfg.agent.model_copy(update={"learn_awake": False})})
    view = system.with_cfg(pcfg)
    out = []
    for i in range(games // 2):
        capture.G.clear()
        awake(view, hooks, cfg.games + games + i, None)
        out.append(_flat(capture.G[-1]))
        bar.update(1)
    return out


def _bar(total: int, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, unit="game", desc="diagnose", disable=not progress)


def _write_rows(path: Path, rows: list[dict]) -> Path:
    f = io.StringIO()
    w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return write_text(path, f.getvalue())


def _write_horizon(out: Path, cfg: Config, system: System, err: np.ndarray, base: np.ndarray):
    rows = []
    names = system.spec.xi_names
    for k in range(err.shape[1]):
        for d, name in enumerate(names):
            rows.append(
                {
                    "k": k + 1,
                    "variable": name,
                    "rms_error": float(np.sqrt(np.mean(err[:, k, :, d] ** 2))),
                    "rms_persistence": float(np.sqrt(np.mean(base[:, k, :, d] ** 2))),
                    "branches": err.shape[0] * err.shape[2],
                }
            )
    return _write_rows(out / "horizon.csv", rows)


def _write_dreams(out, stats, real_reward, r_hat_sum, r_real_sum, horizon):
    rows = []
    for form, st in stats.items():
        ret = np.stack(st["ret"])
        rows.append(
            {
                "form": form,
                "dream_return_mean": float(ret.mean()),
                "dream_return_sd": float(ret.std()),
                "r_hat_mean": float(np.mean(st["mean"])),
                "r_hat_within_dream_sd": float(np.mean(st["spread"])),
                "corr_with_game_reward": _corr(ret, real_reward),
                "steps_ball_in_play": float(np.mean(st["in_play"])) if st["in_play"] else "",
            }
        )
    rows.append(
        {
            "form": f"open-loop branch, {horizon} steps",
            "dream_return_mean": float(r_hat_sum.mean()),
            "dream_return_sd": float(r_hat_sum.std()),
            "r_hat_mean": float(r_hat_sum.mean() / horizon),
            "r_hat_within_dream_sd": "",
            "corr_with_game_reward": _corr(r_hat_sum, r_real_sum),
            "steps_ball_in_play": "",
        }
    )
    return _write_rows(out / "dreams.csv", rows)


def _write_alignment(out, G_real, G_dream, G_plan, n_boot, rng):
    """Each source's first half of games against the second half of the real games, so
    every row (the real first half included: the reference) compares sets of equal size."""
    rows = []
    for part, j in (("W", 0), ("R_pi", 1)):
        real = torch.stack([g[j] for g in G_real])
        h = real.shape[0] // 2
        kinds = [("real (split half)", real[:h])]
        kinds += [(f"dream {f}", torch.stack([g[j] for g in G_dream[f]])[:h]) for f in G_dream]
        kinds += [(f"plan n_fut={n}", torch.stack([g[j] for g in G_plan[n]])[:h]) for n in G_plan]
        for name, A in kinds:
            c = cos_boot(A, real[h:], n_boot, rng)
            rows.append(
                {
                    "update": part,
                    "source": name,
                    "cosine": c["plain"],
                    "ci_low": c["plain_low"],
                    "ci_high": c["plain_high"],
                    "cosine_debiased": c["debiased"],
                    "debiased_ci_low": c["debiased_low"],
                    "debiased_ci_high": c["debiased_high"],
                    "resolved_realizations": c["resolved"],
                    "per_realization": " ".join(f"{x:.3f}" for x in c["per_realization"]),
                    "games": h,
                }
            )
    return _write_rows(out / "alignment.csv", rows)


def _read_rows(path: Path, text: tuple[str, ...], numbers: tuple[str, ...]) -> list[dict]:
    """The rows of a CSV this module wrote, read back for the figure through
    :mod:`biodream.run.safe_io` (a regular file only, bounded; never a wait on a FIFO). A file
    that is not what was written (garbage, no rows, a missing column of ``text`` or
    ``numbers``, a value in ``numbers`` that is not a number) is a one-line
    :class:`RunError`."""
    try:
        rows = list(csv.DictReader(io.StringIO(read_text(path), newline="")))
        if not rows:
            raise ValueError("no rows")
        for i, row in enumerate(rows, 2):
            for col in (*text, *numbers):
                if row.get(col) is None:
                    raise ValueError(f"line {i} has no {col!r}")
            for col in numbers:
                float(row[col])
    except (ValueError, csv.Error) as err:
        raise RunError(f"{path}: not the table diagnose wrote ({err}); run it again") from None
    return rows


def diagnose_figure(out: Path, cfg: Config, source: str) -> Path:
    """``out/diagnose.png`` drawn from the tables ``out/horizon.csv`` (RMS error of the model's
    open-loop ξ against k steps, beside ξ held constant) and ``out/alignment.csv`` (cosine of
    the mean updates G with bootstrap intervals); a damaged table is one-line RunError."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hz = _read_rows(out / "horizon.csv", ("variable",), ("k", "rms_error", "rms_persistence"))
    al = _read_rows(out / "alignment.csv", ("update", "source"), ("cosine", "ci_low", "ci_high"))
    names = list(dict.fromkeys(r["variable"] for r in hz))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    ax = axes[0]
    for i, name in enumerate(names):
        rows = [r for r in hz if r["variable"] == name]
        k = [float(r["k"]) for r in rows]
        ax.plot(k, [float(r["rms_error"]) for r in rows], color=f"C{i}", label=name)
        ax.plot(k, [float(r["rms_persistence"]) for r in rows], color=f"C{i}", ls=":")
    ax.set_xlabel("open-loop steps k")
    ax.set_ylabel("RMS error (world units)")
    ax.set_title("model horizon (dotted: ξ held constant)", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[1]
    for j, part in enumerate(("W", "R_pi")):
        rows = [r for r in al if r["update"] == part]
        y = np.arange(len(rows)) + 0.2 * j
        c = np.array([float(r["cosine"]) for r in rows])
        err = np.array(
            [[c[i] - float(r["ci_low"]), float(r["ci_high"]) - c[i]] for i, r in enumerate(rows)]
        ).T
        ax.errorbar(c, y, xerr=err, fmt="o", ms=4, label=f"G of {part}")
    ax.set_yticks(np.arange(len(rows)) + 0.1, [r["source"] for r in rows], fontsize=7)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("cos(mean G, mean G of other real games), equal halves")
    ax.set_title("gradient alignment (95 % bootstrap over games)", fontsize=9)
    ax.legend(fontsize=7)
    fig.suptitle(f"{cfg.world}, {cfg.realizations} realizations, weights: {source}", fontsize=8)
    path = out / "diagnose.png"
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return path

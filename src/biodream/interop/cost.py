"""``biodream stats RUN_DIR``: what one step and one game of a trained run cost in spikes,
synaptic operations (SynOps), memory and (estimated) energy on neuromorphic hardware.

Counting, from the run's ``metrics.csv`` rates and ``config.json`` step counts:

* spikes per step of a module = rate × N (``agent_rate``, ``model_rate``: spikes per neuron
  per step, measured awake; dreams and plans are estimated with the awake rates);
* one SynOp = one spike delivered to one postsynaptic target. A spike of a module reaches
  its N - 1 recurrent targets (w_ii = 0) and its readout targets (agent: the K policy
  units of R^π; model: the D + 1 units of R^ξ and R^r), so
  SynOps per step = spikes per step × (N - 1 + readout targets);
* the input ξ_in is analog, not spikes: W_in ξ_in is counted apart as dense
  multiply-accumulates (MACs) per step, N × D (agent) and N × (1 + D) (model: the action
  one-hot has one non-zero column);
* steps per game: awake, T_startup (model only) + the game's agent steps (``steps`` column);
  a dream, T_warmup + T_dream (the agent sits out the warm-up with ``dream_init=real``);
  planning, (T - 1) // (2 n_fut) plans of n_fut steps; dreams in every game that had
  them (its metrics.csv row has a ``dream_return``: from game 0 on where
  ``agent.update_every_episode``, the authors' SPEC §6b.1, else from ``start_learn``),
  plans only in games >= start_learn;
* energy = SynOps × 23.6 pJ, the energy of one synaptic spike operation on Intel Loihi
  (M. Davies et al., "Loihi: A Neuromorphic Manycore Processor with On-Chip Learning",
  IEEE Micro 38(1), 2018, table of core energies: 23.6 pJ per synaptic spike op). It covers
  the spike deliveries only: neuron updates, the dense input MACs and learning are not in it.

Memory: parameters are O(N²) (W), plus O(N) per input and readout; the dynamic state is
O(N) per module (v, s, ŝ, e, s̄); learning adds Adam moments (2 × the learned weights) and,
in the online form of SPEC §5, the agent's eligibility traces F and sums G (O(N²)).
Nothing is stored from past episodes: no replay buffer.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from biodream.interop import InteropError

PJ_PER_SYNOP = 23.6
SOURCE = (
    "Davies et al. 2018, 'Loihi: A Neuromorphic Manycore Processor with On-Chip Learning', "
    "IEEE Micro 38(1): 23.6 pJ per synaptic spike op"
)


def _shapes(run_dir: Path) -> dict[str, tuple[int, ...]]:
    """The shapes of the run's trained tensors, read by the verified loader."""
    from biodream.run.directory import RunError
    from biodream.run.trained_state import trained_tensors

    try:
        t, _ = trained_tensors(run_dir)
    except RunError as err:
        raise InteropError(str(err)) from None
    return {k: tuple(v.shape) for k, v in t.items()}


def _mean(rows: list[dict], key: str, where=lambda r: True) -> float:
    vals = [float(r[key]) for r in rows if r.get(key) not in (None, "") and where(r)]
    return sum(vals) / len(vals) if vals else float("nan")


def _metrics_rows(path: Path) -> list[dict]:
    """The rows of a run's metrics.csv, each checked (a damaged file is one InteropError)."""
    from biodream.run.safe_io import RunError, read_text

    if not path.exists():
        raise InteropError(f"{path.parent}: no metrics.csv yet")
    try:
        rows = list(csv.DictReader(io.StringIO(read_text(path), newline="")))
    except (RunError, csv.Error) as err:
        raise InteropError(f"{path}: cannot read it ({err})") from None
    if not rows:
        raise InteropError(f"{path}: no games yet")
    for i, r in enumerate(rows):
        try:
            int(r["game"])
            for k in ("agent_rate", "model_rate", "steps"):
                if r.get(k) not in (None, "") and not math.isfinite(float(r[k])):
                    raise ValueError(k)
        except (KeyError, ValueError, TypeError):
            raise InteropError(f"{path} line {i + 2}: not a metrics row; damaged file") from None
    return rows


def _dreamed_fraction(cfg, rows: list[dict]) -> float:
    """The fraction of the rows (games) after which the dreams ran: those with a
    ``dream_return`` (empty: no dream; :func:`biodream.run.training.play_game` dreams from game
    0 with ``agent.update_every_episode``, else from ``start_learn``). A metrics.csv without
    the column: that schedule, from the config."""
    if not cfg.phases.n_dreams:
        return 0.0
    if "dream_return" in rows[0]:
        return sum(r.get("dream_return") not in (None, "") for r in rows) / len(rows)
    early = cfg.agent.update_every_episode
    return sum(early or int(r["game"]) >= cfg.agent.start_learn for r in rows) / len(rows)


def _per_game(
    cfg, frac_learn: float, frac_dream: float, steps: float, agent: tuple, model: tuple
) -> dict:
    """Per phase, per game: (agent, model) steps and what they cost; ``agent`` and ``model``
    are each module's (SynOps, spikes, input MACs) per step; ``frac_dream`` the fraction of
    games that dreamed, ``frac_learn`` of games that planned (from start_learn on)."""
    (syn_a, spk_a, mac_a), (syn_m, spk_m, mac_m) = agent, model
    ph = cfg.phases
    agent_warm = 0 if ph.dream_init == "real" else ph.T_warmup
    n_plans = (ph.T - 1) // (2 * ph.n_fut) if ph.n_fut else 0
    phases = {
        # (agent steps, model steps) per game, averaged over the run's games
        "awake": (steps, ph.T_startup + steps),
        "dream": (
            frac_dream * ph.n_dreams * (agent_warm + ph.T_dream),
            frac_dream * ph.n_dreams * (ph.T_warmup + ph.T_dream),
        ),
        "planning": (frac_learn * n_plans * ph.n_fut, frac_learn * n_plans * ph.n_fut),
    }
    per_game = {}
    for name, (sa, sm) in phases.items():
        synops = sa * syn_a + sm * syn_m
        per_game[name] = {
            "agent_steps": sa,
            "model_steps": sm,
            "spikes": sa * spk_a + sm * spk_m,
            "synops": synops,
            "input_macs": sa * mac_a + sm * mac_m,
            "energy_uJ": synops * PJ_PER_SYNOP * 1e-6,
        }
    return per_game


def cost_report(run_dir: Path | str) -> dict:
    """The numbers of the cost report as a dict (written as ``cost.json``)."""
    from biodream.run.directory import read_config

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InteropError(f"{run_dir}: no such run directory")
    cfg = read_config(run_dir)
    rows = _metrics_rows(run_dir / "metrics.csv")
    shp = _shapes(run_dir)
    NA, NM = cfg.agent.N, cfg.model.N
    D, K = shp["agent.W_in"][-1], shp["agent.R_pi"][-2]
    ph = cfg.phases
    rate_a, rate_m = _mean(rows, "agent_rate"), _mean(rows, "model_rate")
    steps = _mean(rows, "steps") if "steps" in rows[0] else float(ph.T)
    games = len({int(r["game"]) for r in rows})
    frac_learn = sum(int(r["game"]) >= cfg.agent.start_learn for r in rows) / len(rows)
    frac_dream = _dreamed_fraction(cfg, rows)

    syn_a = rate_a * NA * (NA - 1 + K)  # SynOps per agent step
    syn_m = rate_m * NM * (NM - 1 + D + 1)  # SynOps per model step
    spk_a, spk_m = rate_a * NA, rate_m * NM
    mac_a, mac_m = NA * D, NM * (1 + D)

    per_game = _per_game(
        cfg, frac_learn, frac_dream, steps, (syn_a, spk_a, mac_a), (syn_m, spk_m, mac_m)
    )
    total = {
        k: sum(p[k] for p in per_game.values())
        for k in ("agent_steps", "model_steps", "spikes", "synops", "input_macs", "energy_uJ")
    }
    per_game["total"] = total
    params = {
        "agent": NA * NA + NA * D + K * NA,
        "model": NM * NM + NM * (K + D) + (D + 1) * NM,
    }
    learned = {"agent": NA * NA + K * NA, "model": NM * NM + (D + 1) * NM}
    return {
        "run_dir": str(run_dir),
        "games": games,
        "N": {"agent": NA, "model": NM},
        "D": D,
        "K": K,
        "rates": {"agent": rate_a, "model": rate_m},
        "per_step": {
            "agent": {"spikes": spk_a, "synops": syn_a, "input_macs": mac_a},
            "model": {"spikes": spk_m, "synops": syn_m, "input_macs": mac_m},
        },
        "per_game": per_game,
        "memory": {
            "parameters": params,
            "adam_moments": {k: 2 * v for k, v in learned.items()},
            "state_per_module": {"agent": 5 * NA, "model": 5 * NM},
            "agent_online_traces": 2 * (NA * NA + K * NA),
            "stored_episodes": 0,
        },
        "energy": {"pJ_per_synop": PJ_PER_SYNOP, "source": SOURCE},
        "counting": (
            "SynOp = one spike delivered to one target: spikes x (N - 1 recurrent + readout "
            "targets: K agent, D + 1 model); rates measured awake, also used for dreams and "
            "plans; input W_in xi is analog (dense MACs, counted apart); energy covers SynOps "
            "only"
        ),
    }


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "-"
    a = abs(x)
    if a == 0 or 0.01 <= a < 1e6:
        return f"{x:,.2f}" if a < 100 else f"{x:,.0f}"
    return f"{x:.3g}"


def format_report(rep: dict) -> str:
    """The report as the table ``biodream stats`` prints."""
    L = [
        f"cost of {rep['run_dir']} ({rep['games']} games; N = {rep['N']['agent']} agent, "
        f"{rep['N']['model']} model; D = {rep['D']}, K = {rep['K']})",
        f"counting: {rep['counting']}",
        "",
        f"{'per step':10s} {'rate':>8s} {'spikes':>10s} {'SynOps':>12s} {'input MACs':>12s}",
    ]
    for m in ("agent", "model"):
        s = rep["per_step"][m]
        L.append(
            f"{m:10s} {rep['rates'][m]:>8.4f} {_fmt(s['spikes']):>10s} "
            f"{_fmt(s['synops']):>12s} {_fmt(s['input_macs']):>12s}"
        )
    L += [
        "",
        f"{'per game':10s} {'agent st.':>10s} {'model st.':>10s} {'spikes':>12s} "
        f"{'SynOps':>12s} {'input MACs':>12s} {'energy uJ':>10s}",
    ]
    for name, p in rep["per_game"].items():
        L.append(
            f"{name:10s} {_fmt(p['agent_steps']):>10s} {_fmt(p['model_steps']):>10s} "
            f"{_fmt(p['spikes']):>12s} {_fmt(p['synops']):>12s} {_fmt(p['input_macs']):>12s} "
            f"{_fmt(p['energy_uJ']):>10s}"
        )
    mem = rep["memory"]
    L += [
        "",
        "memory (numbers of values): parameters agent "
        f"{mem['parameters']['agent']:,}, model {mem['parameters']['model']:,} (O(N^2)); "
        f"state {mem['state_per_module']['agent']:,} + {mem['state_per_module']['model']:,} "
        "(O(N): v, s, s_hat, e, s_bar); learning: Adam moments "
        f"{mem['adam_moments']['agent'] + mem['adam_moments']['model']:,}, agent online "
        f"traces F, G {mem['agent_online_traces']:,}; stored episodes: none",
        f"energy: SynOps x {rep['energy']['pJ_per_synop']} pJ ({rep['energy']['source']}); "
        "spike deliveries only",
    ]
    return "\n".join(L)


def write_report(run_dir: Path | str, out: Path | str | None = None) -> tuple[str, Path]:
    """Compute the report, write it as JSON (default RUN_DIR/cost.json); return (table, path)."""
    rep = cost_report(run_dir)
    from biodream.run.safe_io import write_text

    path = Path(out) if out else Path(run_dir) / "cost.json"
    write_text(path, json.dumps(rep, indent=1) + "\n")
    return format_report(rep), path

"""Issue 47's confirmation report (a fair fight), written before any of its runs.

    python docs/results/fair-confirm/report.py > docs/results/fair-confirm/report.txt
    python docs/results/fair-confirm/report.py --root DIR --choice FILE   # elsewhere

The analysis pre-registered in PROTOCOL.md beside this file. The three conditions are the
best cell of each family of the fair screening, as ``choose.py`` printed them into
``docs/results/fair-screening/choose.txt`` (``--choice``): the best learner without a model
(the control), the best learned model's dreams and the best ceiling; each runs with its
screening overrides plus ``realization_offset=400``, n realizations (choose.txt's power-rule
n) x 2000 games, Pong from RAM, ``--preset authors``, in ``ROOT/<slug of its label>/``
(``--root``, default: this folder).

- endpoints, per realization: the AUC (the mean of its 50-game block means from game 50) and
  the final reward (the mean of its last 250 games);
- four primary tests: each dreamer against the no-model learner on each endpoint, one-sided
  Mann-Whitney U (dreamer > learner), Holm over the four; Hodges-Lehmann shifts with their
  exact 95 % intervals (``biodream.stats``, as every confirmation);
- a dreamer **beats the best-tuned learner on an endpoint** when its Holm p there is < 0.05;
  otherwise it is "not shown" there, printed with its interval and the power this design
  had for a 0.2 shift: never "no effect";
- descriptive (Holm over its own two, no verdict): the ceiling against the learned dreams;
- cost per condition: CPU seconds (every part's ``timing.json``), agent interactions and
  simulator steps (``metrics.csv``'s ``interactions``, ``dream_sim_steps``,
  ``dream_env_steps``).

Writes ``ROOT/stats.csv`` (one row per condition). Exits 1, with what is missing, while
choose.txt holds no choice, the registered ``fair-confirm`` panel (once there is one) is not
its choice, or a condition lacks its n x 2000 games with its pre-registered config
(``biodream.confirm.ready_runs``).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import re
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.stats import mannwhitneyu

from biodream import confirm, stats
from biodream.panels import FAIR_FAMILIES, PANELS, Panel, fair_screening

HERE = Path(__file__).resolve().parent
CHOICE = HERE.parent / "fair-screening" / "choose.txt"
OFFSET, GAMES, FIRST_GAME = 400, 2000, 50
ALPHA, TESTS, SHIFT, LEVEL = 0.05, 4, 0.2, 0.95
"""Holm's family-wise level over the four primary tests, the shift the design is powered for
(80 % at ALPHA / TESTS, choose.py's power rule) and the level of the HL intervals."""
ROLES = {"no model": "control", "learned dreams": "dreamer", "ceiling": "dreamer"}
ENDPOINTS = {"AUC": "AUC from game 50", "final": "final reward (last 250 games)"}
HEADER = "The confirmation's conditions (the best cell of each family):"


class NoVerdict(Exception):
    """What is missing for a verdict (printed; the report exits 1)."""


class Choice(NamedTuple):
    """The screening's choice as choose.txt prints it (a NamedTuple: the script is loaded
    outside sys.modules by the tests, where a dataclass cannot resolve its annotations)."""

    labels: dict[str, str]
    """Family -> the chosen cell's label (the screening's)."""
    overrides: dict[str, list[str]]
    """Label -> the cell's screening overrides."""
    n: int
    """Realizations per condition (the power rule's)."""
    design: str
    """choose.txt's power line (pooled screening sd, simulated power), quoted."""
    untuned: list[str]
    """The families whose best cell is still on its lr edge after the extensions."""


def read_choice(path: Path) -> Choice:
    """The three chosen cells and n from choose.txt; :class:`NoVerdict` while it has none."""
    if not path.is_file():
        raise NoVerdict(
            f"{path}: no such file: the fair screening has not chosen yet (choose.py writes "
            "it once every cell is in): no verdict"
        )
    lines = path.read_text().splitlines()
    if HEADER not in lines:
        last = next((x.strip() for x in reversed(lines) if x.strip()), "(empty)")
        raise NoVerdict(
            f"{path} holds no choice yet (no line {HEADER!r}; its last line: {last!r}): no verdict"
        )
    start = lines.index(HEADER) + 1
    labels, overrides = {}, {}
    for line in lines[start : start + len(FAIR_FAMILIES)]:
        fam = next((f for f in FAIR_FAMILIES if line.startswith(f"   {f}: {f}: ")), None)
        if fam is None:
            raise NoVerdict(f"{path}: {line!r} is not '   <family>: <cell label>: <overrides>'")
        rest = line[len(f"   {fam}: ") :]
        cut = rest.find(": ", len(f"{fam}: "))
        if cut < 0:
            raise NoVerdict(f"{path}: {line!r} has no overrides after the cell's label")
        label, sets = rest[:cut], rest[cut + 2 :].split()
        labels[fam], overrides[label] = label, [] if sets == ["(the", "preset)"] else sets
    if set(labels) != set(FAIR_FAMILIES):
        missing = ", ".join(f for f in FAIR_FAMILIES if f not in labels)
        raise NoVerdict(f"{path}: no chosen cell for {missing}: no verdict")
    found = re.search(r"chosen n = (\d+) per condition", "\n".join(lines[start:]))
    if found is None:
        raise NoVerdict(f"{path}: no 'chosen n = N per condition' line: no verdict")
    screening = fair_screening().conditions
    for label, sets in overrides.items():
        if screening.get(label) != sets:
            raise NoVerdict(
                f"{path}: {label!r} with {' '.join(sets)} is not a cell of the fair-screening "
                "panel with these overrides: no verdict"
            )
    at = next((i for i, x in enumerate(lines) if x.startswith("Power:")), None)
    design = " ".join(x.strip() for x in lines[at : at + 2]) if at is not None else ""
    untuned = [
        fam
        for fam in FAIR_FAMILIES
        for i, x in enumerate(lines[:-1])
        if x.startswith(f"{fam}: best ") and "not shown tuned" in lines[i + 1]
    ]
    return Choice(labels, overrides, int(found.group(1)), design, untuned)


def confirmation_panel(choice: Choice) -> Panel:
    """The panel the protocol registers: each chosen cell's overrides plus the offset, n x
    2000 games, Pong from RAM, the default (authors) preset; folders slug(label)."""
    conditions = {
        choice.labels[fam]: [*choice.overrides[choice.labels[fam]], f"realization_offset={OFFSET}"]
        for fam in FAIR_FAMILIES
    }
    learner = choice.labels["no model"]
    return Panel(
        name="fair-confirm",
        title="Fair confirmation",
        world="pong-ram",
        conditions=conditions,
        realizations=choice.n,
        games=GAMES,
        plot="study",
        reports="-",
        paper=False,
        extra={
            "control": [(choice.labels[f], learner) for f in FAIR_FAMILIES[1:]],
            "first_game": FIRST_GAME,
        },
    )


def same_as_registered(panel: Panel) -> str:
    """'' where ``fair-confirm`` is not registered yet or is ``panel`` in what its runs
    compute; else how it differs (the registered panel must run what choose.txt chose)."""
    reg = PANELS.get("fair-confirm")
    if reg is None:
        return ""
    wanted = (panel.conditions, panel.realizations, panel.games, panel.world, panel.preset)
    have = (reg.conditions, reg.realizations, reg.games, reg.world, reg.preset)
    names = ("conditions", "realizations", "games", "world", "preset")
    return ", ".join(k for k, a, b in zip(names, wanted, have, strict=True) if a != b)


def per_realization_sum(m: stats.RunMetrics, column: str) -> np.ndarray:
    """(R,) ``column`` summed over each realization's games (absent or empty: 0)."""
    if column not in m.columns:
        return np.zeros(m.n_realizations)
    return np.nansum(m.columns[column], axis=1)


def cpu_seconds(cond: Path) -> float:
    """One core's CPU seconds of a condition: column 4 of every block of every part's
    timing.json (docs/results/ceiling-confirm/cost.py); NaN where one is missing."""
    total = 0.0
    for run in stats.condition_runs(cond):
        try:
            blocks = json.loads((run / "timing.json").read_text())["blocks"]
        except (OSError, ValueError, KeyError):
            return math.nan
        if any(len(b) < 4 for b in blocks):
            return math.nan
        total += sum(float(b[3]) for b in blocks)
    return total


def one_sided(a: np.ndarray, b: np.ndarray) -> float:
    """Mann-Whitney U p-value, H1: a > b (as :func:`biodream.stats.contrasts` computes it)."""
    return float(mannwhitneyu(a, b, alternative="greater").pvalue)


def power(n: int, sd: float, draws: int = 2000) -> float:
    """The one-sided Mann-Whitney's power at ALPHA / TESTS for a SHIFT between two normal
    samples of n with this sd (choose.py's simulation, seed 0)."""
    rng = np.random.default_rng(0)
    a = rng.normal(SHIFT, sd, (draws, n))
    b = rng.normal(0.0, sd, (draws, n))
    p = mannwhitneyu(a, b, alternative="greater", axis=1).pvalue
    return float(np.mean(p < ALPHA / TESTS))


def _f(v: float, spec: str = "+.3f") -> str:
    return "-" if v != v else format(v, spec)


def _tests(pairs: list[tuple[str, str]], values: dict[str, dict[str, np.ndarray]]) -> list[dict]:
    """One row per (pair, endpoint): shift of the means, HL shift and its exact interval,
    one-sided p and Holm p over the rows given."""
    rows = []
    for cond, ctrl in pairs:
        for ep in ENDPOINTS:
            a, b = values[ep][cond], values[ep][ctrl]
            hl, low, high = stats.hodges_lehmann(a, b, LEVEL)
            sd = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
            rows.append(
                {
                    "condition": cond,
                    "control": ctrl,
                    "endpoint": ep,
                    "shift": float(a.mean() - b.mean()),
                    "hl": hl,
                    "low": low,
                    "high": high,
                    "p": one_sided(a, b),
                    "sd": sd,
                }
            )
    adj = stats.holm({str(i): r["p"] for i, r in enumerate(rows)})
    for i, r in enumerate(rows):
        r["p_holm"] = adj[str(i)]
    return rows


def _print_tests(rows: list[dict], what: str) -> None:
    width = max(len(r["condition"]) for r in rows)
    ctrl_w = max(len(r["control"]) for r in rows)
    print(
        f"{'condition':{width}s}  {'control':{ctrl_w}s}  {'endpoint':8s}  shift (means)  "
        f"HL shift [exact 95% CI]   p (one-sided)  p Holm"
    )
    for r in rows:
        ci = f"{_f(r['hl'])} [{_f(r['low'])}, {_f(r['high'])}]"
        print(
            f"{r['condition']:{width}s}  {r['control']:{ctrl_w}s}  {r['endpoint']:8s}  "
            f"{r['shift']:+13.3f}  {ci:24s}  {r['p']:13.3g}  {r['p_holm']:.3g}"
        )
    print(
        f"({what}; one-sided Mann-Whitney U, condition > control; Holm over these "
        f"{len(rows)}; HL: Hodges-Lehmann shift, condition - control, with its exact 95 % "
        "interval)"
    )


def _answer(cond: str, ctrl: str, rows: list[dict], n: int) -> str:
    """The answer line of one primary contrast (PROTOCOL.md, "Decision rule")."""
    parts, shown = [], []
    for r in rows:
        name = ENDPOINTS[r["endpoint"]]
        ci = f"HL {r['hl']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}], Holm p {r['p_holm']:.3g}"
        if r["p_holm"] < ALPHA:
            size = "at least" if r["hl"] >= SHIFT else "below"
            shown.append(name)
            parts.append(f"{name}: beats it ({ci}; the HL shift is {size} the design's {SHIFT})")
        else:
            pw = power(n, r["sd"])
            below = "; the interval lies below 0 (descriptive: not tested)" if r["high"] < 0 else ""
            parts.append(
                f"{name}: not shown ({ci}; power for a {SHIFT} shift at n = {n} and the sd "
                f"here, {r['sd']:.3f}: {pw:.2f}{below}): not evidence of no effect"
            )
    head = (
        f"BEATS the best-tuned learner on the {' and the '.join(shown)}"
        if shown
        else "a gain over the best-tuned learner is NOT SHOWN on either endpoint"
    )
    return f"{cond} vs {ctrl}: {head}\n   " + "\n   ".join(parts)


def write_csv(path: Path, summary: list[dict], tests: list[dict]) -> None:
    """stats.csv: one row per condition (summary, cost, and for a dreamer its two primary
    tests against the learner; empty cells: none, e.g. the learner's own tests)."""
    cols = [
        "condition",
        "family",
        "role",
        "realizations",
        "games",
        "auc_mean",
        "auc_sem",
        "auc_sd",
        "final_mean",
        "final_sem",
        "final_sd",
        "cpu_seconds",
        "interactions_per_realization",
        "dream_sim_steps_per_realization",
        "dream_env_steps_per_realization",
    ]
    test_cols = ["shift", "hl", "hl_low", "hl_high", "p_one_sided", "p_holm"]
    for ep in ENDPOINTS:
        cols += [f"{ep}_vs_learner_{c}" for c in test_cols]
    f = io.StringIO(newline="")
    w = csv.writer(f)
    w.writerow(cols)
    for s in summary:
        row = dict(s)
        for t in (t for t in tests if t["condition"] == s["condition"]):
            vals = [t["shift"], t["hl"], t["low"], t["high"], t["p"], t["p_holm"]]
            pairs = zip(test_cols, vals, strict=True)
            row.update({f"{t['endpoint']}_vs_learner_{c}": v for c, v in pairs})
        cells = [row.get(c, "") for c in cols]
        w.writerow(["" if isinstance(c, float) and math.isnan(c) else c for c in cells])
    path.write_text(f.getvalue())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=HERE, help="the condition folders' parent")
    ap.add_argument("--choice", type=Path, default=CHOICE, help="the screening's choose.txt")
    args = ap.parse_args(argv)
    try:
        choice = read_choice(args.choice)
    except NoVerdict as err:
        print(err)
        return 1
    panel = confirmation_panel(choice)
    differs = same_as_registered(panel) if args.choice.resolve() == CHOICE.resolve() else ""
    if differs:
        print(
            f"the registered panel fair-confirm is not {args.choice}'s choice ({differs} "
            "differ): no verdict"
        )
        return 1
    dirs = confirm.ready_runs(panel, args.root)
    if dirs is None:
        print(
            f"(each condition: {choice.n} realizations {OFFSET}-{OFFSET + choice.n - 1} x "
            f"{GAMES} games in {args.root}/<slug of its label>/)"
        )
        return 1
    runs = {label: stats.load_metrics(d) for label, d in dirs.items()}
    values = {
        "AUC": {k: stats.auc(m, first_game=FIRST_GAME) for k, m in runs.items()},
        "final": {k: stats.final_reward(m) for k, m in runs.items()},
    }
    learner = choice.labels["no model"]
    dreamers = [choice.labels[f] for f in FAIR_FAMILIES[1:]]
    n = choice.n

    print(
        f"Fair confirmation (issue 47): realizations {OFFSET}-{OFFSET + n - 1} x {GAMES} games "
        "per condition, Pong from RAM, --preset authors"
    )
    print(f"conditions: the best cell of each family of the fair screening ({args.choice.name})")
    print(f"design ({args.choice.name}): {choice.design or '-'}")
    for fam in choice.untuned:
        print(
            f"{fam}: not shown tuned (its best cell is on its lr grid's edge after the extensions)"
        )
    print(
        f"AUC: each realization's mean of the 50-game block means from game {FIRST_GAME}; "
        f"final reward: each realization's mean of its last {stats.FINAL_GAMES} games"
    )
    print(
        "'± s.e.m.': the standard error of the mean over the realizations; "
        "'sd': their standard deviation\n"
    )

    summary = []
    width = max(len(k) for k in runs)
    print(
        f"{'condition':{width}s}  {'family':14s}  {'n':>3s}  {'games':>5s}  AUC mean ± s.e.m.  "
        "AUC sd  final mean ± s.e.m.  final sd"
    )
    for fam in FAIR_FAMILIES:
        k = choice.labels[fam]
        m = runs[k]
        auc_mean, auc_sem = stats.mean_sem(values["AUC"][k])
        fin_mean, fin_sem = stats.mean_sem(values["final"][k])
        row = {
            "condition": k,
            "family": fam,
            "role": ROLES[fam],
            "realizations": m.n_realizations,
            "games": m.n_games,
            "auc_mean": auc_mean,
            "auc_sem": auc_sem,
            "auc_sd": float(values["AUC"][k].std(ddof=1)),
            "final_mean": fin_mean,
            "final_sem": fin_sem,
            "final_sd": float(values["final"][k].std(ddof=1)),
            "cpu_seconds": cpu_seconds(dirs[k]),
            "interactions_per_realization": float(m.interactions[:, -1].mean()),
            "dream_sim_steps_per_realization": float(
                per_realization_sum(m, "dream_sim_steps").mean()
            ),
            "dream_env_steps_per_realization": float(
                per_realization_sum(m, "dream_env_steps").mean()
            ),
        }
        summary.append(row)
        print(
            f"{k:{width}s}  {fam:14s}  {m.n_realizations:3d}  {m.n_games:5d}  "
            f"{auc_mean:+.3f} ± {auc_sem:.3f}     {row['auc_sd']:.3f}   "
            f"{fin_mean:+.3f} ± {fin_sem:.3f}       {row['final_sd']:.3f}"
        )
    print()
    print(
        f"cost: {'condition':{width}s}  {'CPU s (1 core)':>14s}  {'CPU s / real.':>13s}  "
        f"{'interactions / real.':>20s}  {'sim steps / real.':>17s}  {'env steps / real.':>17s}"
    )
    for row in summary:
        cpu = row["cpu_seconds"]
        each = cpu / row["realizations"]
        print(
            f"      {row['condition']:{width}s}  {_f(cpu, ',.0f'):>14s}  {_f(each, ',.0f'):>13s}  "
            f"{row['interactions_per_realization']:20,.0f}  "
            f"{row['dream_sim_steps_per_realization']:17,.0f}  "
            f"{row['dream_env_steps_per_realization']:17,.0f}"
        )
    print(
        "(CPU s: the sum of every part's timing.json blocks, one core each ('-': a part "
        "lacks it); interactions: the agent's steps in the real game, metrics.csv's "
        "'interactions' after the last game; sim steps: the emulator steps of dreams that "
        "step it, 'dream_sim_steps'; env steps: the env steps of dreams started from a real "
        "reset, 'dream_env_steps'; all per realization (mean over the realizations); sim and "
        "env steps are not agent interactions, and not free)\n"
    )

    print("primary: each dreamer against the best learner without a model, both endpoints")
    primary = _tests([(d, learner) for d in dreamers], values)
    _print_tests(primary, "AUC: from game 50; final: last 250 games")
    print()
    for d in dreamers:
        print(_answer(d, learner, [r for r in primary if r["condition"] == d], n))
    print(
        f"(a dreamer beats the best-tuned learner on an endpoint when its Holm p there is "
        f"< {ALPHA}; a gain not shown is not evidence of no effect: its interval and the "
        "power are beside it)\n"
    )

    print("secondary (descriptive; Holm over these two only, not part of the verdict)")
    _print_tests(
        _tests([(dreamers[1], dreamers[0])], values), "the ceiling against the learned dreams"
    )
    write_csv(args.root / "stats.csv", summary, primary)
    return 0


if __name__ == "__main__":
    sys.exit(main())

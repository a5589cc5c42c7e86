"""Learning-curve statistics of saved runs: block averages, final reward, AUC, tests.

Everything here reads ``metrics.csv`` files (one row per (realization, game), see
``docs/CONTRACTS.md``) and nothing else; pandas is not used.  A *condition directory*
holds one run (``metrics.csv`` at its top) or a run split over processes by realization
(``part<k>/metrics.csv``, k = the part's first realization); :func:`load_metrics` merges
the parts back into one (R, G) table.

The paper's conventions (Fig 2C-E, 3C-D):

- x axis: interactions with the real environment in units of :data:`INTERACTION_UNIT`
  = 5,000 (50 games of 100 steps);
- y axis: reward per game averaged over blocks of :data:`BLOCK` = 50 games;
- final reward: mean over each realization's last :data:`FINAL_GAMES` = 250 games, then
  mean ± standard error over realizations.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

from biodream.run.safe_io import RunError, read_text, write_text

INTERACTION_UNIT = 5000
"""Interactions per x-axis unit of the paper's curves."""
BLOCK = 50
"""Games per block average."""
FINAL_GAMES = 250
"""Last games per realization that make the final reward."""

_PART = re.compile(r"^part(\d+)$")


class StatsError(ValueError):
    """Saved metrics that cannot be read or merged."""


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one condition as arrays over (realization, game).

    Realizations that ran fewer games (an unfinished run) are cut to the games all have.
    """

    realization: np.ndarray
    """(R,) realization indices, ascending."""
    game: np.ndarray
    """(G,) game indices shared by every realization."""
    columns: dict[str, np.ndarray] = field(repr=False)
    """Every numeric column of metrics.csv as (R, G) float arrays (empty cell: NaN)."""

    @property
    def reward(self) -> np.ndarray:
        """(R, G) reward per game."""
        return self.columns["reward"]

    @property
    def interactions(self) -> np.ndarray:
        """(R, G) cumulative interactions with the real environment after each game."""
        return self.columns["interactions"]

    @property
    def n_realizations(self) -> int:
        return len(self.realization)

    @property
    def n_games(self) -> int:
        return len(self.game)


# --------------------------------------------------------------------------- loading


def run_parts(run_dir: Path) -> list[Path]:
    """The directories that hold the pieces of one condition: itself and/or ``part<k>/``."""
    run_dir = Path(run_dir)
    parts = []
    if (run_dir / "config.json").exists() or (run_dir / "metrics.csv").exists():
        parts.append(run_dir)
    subs = [p for p in run_dir.glob("part*") if p.is_dir() and _PART.match(p.name)]
    parts += sorted(subs, key=lambda p: int(_PART.match(p.name).group(1)))  # type: ignore[union-attr]
    return parts


def condition_runs(cond: Path) -> list[Path]:
    """A condition's runs: the folder itself where it is one run (``config.json``), else its
    ``part<k>/`` runs in order of k (:func:`run_parts`)."""
    cond = Path(cond)
    if (cond / "config.json").exists():
        return [cond]
    return [p for p in run_parts(cond) if p != cond]


def _float(text: str | None, where: str) -> float:
    """An empty cell is NaN; anything else must be a number (a damaged row is refused)."""
    if text is None or text.strip() == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise StatsError(f"{where}: {text[:20]!r} is not a number; damaged file") from None


def _nan_for_empty(body: str) -> str:
    """A CSV body with each empty cell written ``nan`` (an empty cell is NaN, :func:`_float`)."""
    t = ("\n" + body).replace(",,", ",nan,").replace(",,", ",nan,")  # the 2nd: runs of them
    t = t.replace("\n,", "\nnan,").replace(",\n", ",nan\n")
    return t[1:] + ("nan" if t.endswith(",") else "")


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    """The column names and the values (n, k) of one metrics.csv, its rows in file order.

    A plain numeric table (every row complete, every cell a number or empty) is parsed in
    one go by numpy; anything else (a damaged cell, a row cut short, quotes) is read row by
    row (:func:`_rows_one_by_one`), which says where the damage is."""
    try:
        text = read_text(path, None)
    except RunError as err:
        raise StatsError(str(err)) from None
    head, _, body = text.replace("\r\n", "\n").partition("\n")
    names = next(csv.reader([head]), [])
    missing = {"realization", "game", "interactions", "reward"} - set(names)
    if missing:
        raise StatsError(f"{path}: missing columns {', '.join(sorted(missing))}")
    if not body.strip():
        return names, np.zeros((0, len(names)))
    if '"' not in body and len(set(names)) == len(names):
        try:
            values = np.loadtxt(io.StringIO(_nan_for_empty(body)), delimiter=",",
                                dtype=np.float64, ndmin=2, comments=None)  # fmt: skip
        except ValueError:
            pass  # not plain: read it row by row
        else:
            if values.shape[1] == len(names):
                return names, values
    return names, _rows_one_by_one(path, text, names)


def _rows_one_by_one(path: Path, text: str, names: list[str]) -> np.ndarray:
    """:func:`_table` for a text that is not a plain numeric table: its rows (n, k), or the
    row and cell that are damaged. A last row cut short by a kill is left out (the run
    rewrites it on resume)."""
    with io.StringIO(text, newline="") as f:
        table = list(csv.DictReader(f))
    out = []
    for i, row in enumerate(table):
        where = f"{path} line {i + 2}"
        if None in row.values() and i == len(table) - 1:
            break  # a last row cut short by a kill (the run rewrites it on resume)
        if None in row or None in row.values():
            raise StatsError(f"{where}: not one cell per column; damaged file")
        out.append([_float(row[k], where) for k in names])
    return np.array(out, dtype=np.float64).reshape(len(out), len(names))


def _add_rows(path: Path, names: list[str], values: np.ndarray, seen: set) -> list:
    """The (realization, game) keys of one file's rows, checked: integers, and none that an
    earlier row (of this file or of the parts before it, ``seen``) already has."""
    r, g = values[:, names.index("realization")], values[:, names.index("game")]
    bad = ~(np.isfinite(r) & np.isfinite(g) & (r == np.trunc(r)) & (g == np.trunc(g)))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise StatsError(f"{path} line {i + 2}: realization and game must be integers")
    keys = list(zip(r.astype(np.int64).tolist(), g.astype(np.int64).tolist(), strict=True))
    if len(set(keys)) != len(keys) or not seen.isdisjoint(keys):
        for key in keys:
            if key in seen:
                raise StatsError(
                    f"{path}: realization {key[0]} game {key[1]} appears twice (two parts overlap?)"
                )
            seen.add(key)
    seen.update(keys)
    return keys


def load_metrics(run_dir: Path) -> RunMetrics:
    """Read and merge the ``metrics.csv`` of a condition directory (parts included)."""
    run_dir = Path(run_dir)
    files = [p / "metrics.csv" for p in run_parts(run_dir) if (p / "metrics.csv").exists()]
    if not files:
        raise StatsError(f"{run_dir}: no metrics.csv (nor part*/metrics.csv) found")
    names: list[str] = []
    tables, keys, seen = [], [], set()  # type: ignore[var-annotated]
    for path in files:
        try:
            cols, values = _table(path)
        except (UnicodeDecodeError, csv.Error, IsADirectoryError) as err:
            raise StatsError(f"{path}: not a text CSV ({err})") from None
        names += [c for c in cols if c not in names]
        tables.append((cols, values))
        keys += _add_rows(path, cols, values, seen)
    if not keys:
        raise StatsError(f"{run_dir}: metrics.csv holds no game yet")
    reals = sorted({r for r, _ in keys})
    games_of: dict[int, set[int]] = {r: set() for r in reals}
    for r, g in keys:
        games_of[r].add(g)
    common = sorted(set.intersection(*games_of.values()))
    if not common:
        raise StatsError(f"{run_dir}: the realizations share no game")
    row = {key: i for i, key in enumerate(keys)}
    at = np.array([[row[(r, g)] for g in common] for r in reals], dtype=np.int64)
    columns = {}
    for name in names:
        if name in ("realization", "game"):
            continue
        col = np.concatenate([v[:, c.index(name)] if name in c else np.full(len(v), math.nan)
                              for c, v in tables])  # fmt: skip
        columns[name] = col[at]
    return RunMetrics(np.array(reals), np.array(common), columns)


# --------------------------------------------------------------------------- measures


def block_curve(m: RunMetrics, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Block averages of the reward.

    Returns ``(x, y, x_r)``: x (nb,) mean over realizations of the interactions at the end
    of each block, in units of :data:`INTERACTION_UNIT`; y (R, nb) mean reward of each
    block; x_r (R, nb) each realization's own interactions at the block end (raw count).
    A last, incomplete block averages the games it has.
    """
    starts = range(0, m.n_games, block)
    y = np.stack([m.reward[:, s : s + block].mean(axis=1) for s in starts], axis=1)
    ends = [min(s + block, m.n_games) - 1 for s in starts]
    x_r = m.interactions[:, ends]
    return x_r.mean(axis=0) / INTERACTION_UNIT, y, x_r


def final_reward(m: RunMetrics, last: int = FINAL_GAMES) -> np.ndarray:
    """(R,) mean reward of each realization's last ``last`` games (all, if fewer)."""
    return m.reward[:, -last:].mean(axis=1)


def first_block(first_game: int, block: int = BLOCK) -> int:
    """Index of the first ``block``-game block that starts at game ``first_game`` or later."""
    return -(-first_game // block)


def has_blocks_from(n_games: int, first_game: int, block: int = BLOCK) -> bool:
    """Whether a run of ``n_games`` has a block starting at or after ``first_game``."""
    return first_block(first_game, block) * block < n_games


def auc(m: RunMetrics, block: int = BLOCK, first_game: int = 0) -> np.ndarray:
    """(R,) area under each realization's learning curve: the mean of its block rewards,
    over the blocks that start at game ``first_game`` or later (the pre-registered studies: 50)."""
    y = block_curve(m, block)[1]
    first = first_block(first_game, block)
    if first >= y.shape[1]:
        raise StatsError(f"no {block}-game block starts at game {first_game} or later")
    return y[:, first:].mean(axis=1)


def first_crossing(x: np.ndarray, y: np.ndarray, threshold: float) -> float:
    """The first ``x[i]`` with ``y[i] >= threshold`` (NaN: never reached)."""
    hit = np.flatnonzero(np.asarray(y) >= threshold)
    return float(x[hit[0]]) if hit.size else math.nan


def interactions_to_threshold(
    m: RunMetrics, threshold: float = 0.0, block: int = BLOCK
) -> np.ndarray:
    """(R,) interactions each realization needed until a block mean first reached
    ``threshold`` (NaN: never)."""
    _, y, x_r = block_curve(m, block)
    return np.array([first_crossing(x_r[r], y[r], threshold) for r in range(len(y))])


def mean_sem(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of the mean over realizations (sem NaN for one value)."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return math.nan, math.nan
    sem = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
    return float(v.mean()), sem


def mann_whitney(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Mann-Whitney U p-value between two samples (NaN if one is empty)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size == 0 or b.size == 0:
        return math.nan
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


# --------------------------------------------------------------------------- tables


@dataclass(frozen=True)
class ConditionStats:
    """The summary numbers of one condition."""

    condition: str
    realizations: int
    games: int
    final_mean: float
    final_sem: float
    auc_mean: float
    auc_sem: float
    threshold: float
    crossing_mean_curve: float
    """Interactions at which the realization-mean block curve first reaches the threshold."""
    crossing_median: float
    """Median over realizations of their own crossing (never reached counts as +inf)."""
    reached: int
    """Realizations that reached the threshold."""
    auc_values: np.ndarray = field(repr=False)
    """(R,) per-realization AUC, the sample of the Mann-Whitney tests."""


@dataclass(frozen=True)
class StatsTable:
    rows: list[ConditionStats]
    p_auc: dict[tuple[str, str], float]
    """Two-sided Mann-Whitney p-value on per-realization AUC for each pair of conditions."""


def condition_stats(
    label: str, m: RunMetrics, threshold: float = 0.0, block: int = BLOCK
) -> ConditionStats:
    x, y, _ = block_curve(m, block)
    a = auc(m, block)
    cross = interactions_to_threshold(m, threshold, block)
    med = float(np.median(np.where(np.isnan(cross), np.inf, cross)))
    return ConditionStats(
        condition=label,
        realizations=m.n_realizations,
        games=m.n_games,
        final_mean=mean_sem(final_reward(m))[0],
        final_sem=mean_sem(final_reward(m))[1],
        auc_mean=mean_sem(a)[0],
        auc_sem=mean_sem(a)[1],
        threshold=threshold,
        crossing_mean_curve=first_crossing(x * INTERACTION_UNIT, y.mean(axis=0), threshold),
        crossing_median=med if math.isfinite(med) else math.nan,
        reached=int((~np.isnan(cross)).sum()),
        auc_values=a,
    )


def summarize(
    runs: Mapping[str, Path | RunMetrics], threshold: float = 0.0, block: int = BLOCK
) -> StatsTable:
    """Statistics of each condition (label → condition directory or loaded metrics)."""
    rows = [
        condition_stats(
            label, run if isinstance(run, RunMetrics) else load_metrics(run), threshold, block
        )
        for label, run in runs.items()
    ]
    p = {
        (a.condition, b.condition): mann_whitney(a.auc_values, b.auc_values)
        for i, a in enumerate(rows)
        for b in rows[i + 1 :]
    }
    return StatsTable(rows, p)


_COLUMNS = (
    "condition",
    "realizations",
    "games",
    "final_mean",
    "final_sem",
    "auc_mean",
    "auc_sem",
    "threshold",
    "crossing_mean_curve",
    "crossing_median",
    "reached",
)


def _p(table: StatsTable, a: str, b: str) -> float:
    if a == b:
        return math.nan
    return table.p_auc.get((a, b), table.p_auc.get((b, a), math.nan))


def write_stats(table: StatsTable, path: Path) -> Path:
    """``stats.csv``: one row per condition; ``p_auc_vs:<other>`` columns hold the
    Mann-Whitney p-values; empty cells are NaN (e.g. a threshold never reached)."""
    labels = [r.condition for r in table.rows]
    path = Path(path)
    f = io.StringIO(newline="")
    w = csv.writer(f)
    w.writerow([*_COLUMNS, *(f"p_auc_vs:{b}" for b in labels)])
    for r in table.rows:
        cells = [getattr(r, c) for c in _COLUMNS] + [_p(table, r.condition, b) for b in labels]
        w.writerow(["" if isinstance(c, float) and math.isnan(c) else c for c in cells])
    write_text(path, f.getvalue())
    return path


def _fmt(v: float, spec: str = ".3f") -> str:
    return "-" if math.isnan(v) else format(v, spec)


def _fmt_int(v: float) -> str:
    return "never" if math.isnan(v) else f"{v:,.0f}"


def format_table(table: StatsTable) -> str:
    """An aligned text table of :func:`summarize`'s result, p-values below."""
    head = [
        "condition",
        "R",
        "games",
        "final reward",
        "AUC",
        "to threshold (mean curve)",
        "to threshold (median)",
        "reached",
    ]
    body = [
        [
            r.condition,
            str(r.realizations),
            str(r.games),
            f"{_fmt(r.final_mean)} ± {_fmt(r.final_sem)}",
            f"{_fmt(r.auc_mean)} ± {_fmt(r.auc_sem)}",
            _fmt_int(r.crossing_mean_curve),
            _fmt_int(r.crossing_median),
            f"{r.reached}/{r.realizations}",
        ]
        for r in table.rows
    ]
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        for row in [head, *body]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    if table.rows:
        lines.append(
            f"(threshold: block mean reward >= {table.rows[0].threshold:g}; "
            f"final: last {FINAL_GAMES} games; AUC: mean of {BLOCK}-game blocks)"
        )
    for (a, b), p in table.p_auc.items():
        lines.append(f"Mann-Whitney U on AUC, {a} vs {b}: p = {_fmt(p, '.3g')}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- contrasts


def contrast_pairs(
    control: str | Sequence[str] | Sequence[tuple[str, str]], labels: Sequence[str]
) -> list[tuple[str, str]]:
    """(condition, control) pairs: against a label or each of a list of labels, every other
    of ``labels``; or the pairs themselves when ``control`` is a list of pairs."""
    if isinstance(control, str):
        control = [control]
    items = list(control)
    if items and all(isinstance(c, (tuple, list)) for c in items):
        return [(str(k), str(c)) for k, c in items]
    controls = [str(c) for c in items]
    return [(k, c) for c in controls for k in labels if k not in controls]


def hodges_lehmann(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """The Hodges-Lehmann shift of a over b, median_{i,j}(a_i - b_j), and its ``level``
    confidence interval [D_(k), D_(mn+1-k)] from the exact null distribution of the
    Mann-Whitney U (k - 1 = the largest u with P(U <= u) <= (1 - level) / 2; no ties)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = np.sort(np.subtract.outer(a, b).ravel())
    if d.size == 0:
        return math.nan, math.nan, math.nan
    cdf = np.cumsum(u_distribution(a.size, b.size))
    k = int(np.searchsorted(cdf, (1 - level) / 2, side="right"))  # P(U <= k - 1) <= alpha/2
    if k == 0:  # samples too small for this level
        return float(np.median(d)), -math.inf, math.inf
    return float(np.median(d)), float(d[k - 1]), float(d[d.size - k])


def u_distribution(m: int, n: int) -> np.ndarray:
    """P(U = u), u = 0..mn, of the Mann-Whitney U of samples of m and n under H0 (no ties):
    the coefficients of the Gaussian binomial [m+n choose m]_q, counted by recursion."""
    # f[j][u]: ways for (i, j) samples; f_i,j(u) = f_{i-1,j}(u - j) + f_{i,j-1}(u)
    f = [np.ones(1)] * (n + 1)
    for i in range(1, m + 1):
        g = [np.ones(1)]
        for j in range(1, n + 1):
            c = np.zeros(i * j + 1)
            up = f[j]  # (i - 1, j): shifted by j
            c[j : j + up.size] += up
            c[: g[j - 1].size] += g[j - 1]
            g.append(c)
        f = g
    return f[n] / f[n].sum()


def holm(p: Mapping[str, float]) -> dict[str, float]:
    """Holm-Bonferroni adjusted p-values (step-down, monotone, capped at 1)."""
    order = sorted(p, key=lambda k: p[k])
    out, running = {}, 0.0
    for i, k in enumerate(order):
        running = max(running, min(1.0, (len(order) - i) * p[k]))
        out[k] = running
    return out


@dataclass(frozen=True)
class Contrast:
    """A condition against a control on the per-realization AUC from ``first_game``."""

    condition: str
    control: str
    auc_mean: float
    auc_sem: float
    shift_mean: float
    """Difference of the mean AUCs (condition - control)."""
    hl_shift: float
    hl_low: float
    hl_high: float
    p_greater: float
    """One-sided Mann-Whitney U p-value, H1: condition > control."""
    p_holm: float
    """``p_greater`` Holm-adjusted over every contrast of the table."""


def contrasts(
    runs: Mapping[str, Path | RunMetrics],
    control: str | Sequence[str] | Sequence[tuple[str, str]],
    first_game: int = BLOCK,
    block: int = BLOCK,
    level: float = 0.95,
) -> list[Contrast]:
    """Every other condition of ``runs`` against each control (a label or a list of them),
    or the (condition, control) pairs given: AUC over blocks from ``first_game``, mean shift,
    Hodges-Lehmann shift with its ``level`` interval, one-sided Mann-Whitney (condition >
    control) and Holm's correction over all the pairs (docs/dreams-that-pay.md's protocol)."""
    pairs = contrast_pairs(control, list(runs))
    for k in {x for pair in pairs for x in pair}:
        if k not in runs:
            raise StatsError(f"condition or control {k!r} is not one of {sorted(runs)}")
    a = {
        k: auc(v if isinstance(v, RunMetrics) else load_metrics(v), block, first_game)
        for k, v in runs.items()
    }
    p = {
        f"{k}\0{c}": float(mannwhitneyu(a[k], a[c], alternative="greater").pvalue) for k, c in pairs
    }
    adj = holm(p)
    rows = []
    for k, c in pairs:
        hl = hodges_lehmann(a[k], a[c], level)
        mean, sem = mean_sem(a[k])
        shift = mean - mean_sem(a[c])[0]
        rows.append(Contrast(k, c, mean, sem, shift, *hl, p[f"{k}\0{c}"], adj[f"{k}\0{c}"]))
    return rows


def format_contrasts(
    rows: list[Contrast], first_game: int = BLOCK, level: float = 0.95, block: int = BLOCK
) -> str:
    """An aligned text table of :func:`contrasts`."""
    if not rows:
        return ""
    head = [
        "condition",
        "control",
        "AUC",
        "shift (means)",
        f"HL shift [{level:.0%} CI]",
        "p (>)",
        "p Holm",
    ]
    body = [
        [
            r.condition,
            r.control,
            f"{_fmt(r.auc_mean)} ± {_fmt(r.auc_sem)}",
            f"{r.shift_mean:+.3f}",
            f"{r.hl_shift:+.3f} [{r.hl_low:+.3f}, {r.hl_high:+.3f}]",
            _fmt(r.p_greater, ".3g"),
            _fmt(r.p_holm, ".3g"),
        ]
        for r in rows
    ]
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
        for row in [head, *body]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append(
        f"(AUC = mean of the {block}-game blocks from game {first_game}; one-sided "
        f"Mann-Whitney U, condition > control; Holm over {len(rows)} contrasts; HL: "
        "Hodges-Lehmann shift of the AUC, exact interval)"
    )
    return "\n".join(lines)

"""Parameter sweeps: one run directory per point of a grid of ``--set`` values.

``biodream sweep --grid model.lr_W=0.001,0.002 --grid agent.c_y=3,5 --out runs/sweep``
trains the 2 x 2 points of the cartesian product into ``runs/sweep/<point>/``, named from
its values (``model.lr_W=0.001__agent.c_y=3``). A point already done with the same config
is skipped and an unfinished one resumed, so the same command continues a sweep; one whose
directory holds another config is an error. Then :func:`summarize` writes
``summary.csv`` and returns a table of each point's final reward.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from biodream.core.config import Config, ConfigError, known_keys, resolve
from biodream.experiments import curve_stats as stats
from biodream.experiments import parallel
from biodream.experiments.panels import ExperimentError
from biodream.experiments.scheduling import plan_tasks
from biodream.run.safe_io import RunError, locked_folder, write_text


@dataclass(frozen=True)
class GridPoint:
    """One point of a grid: (key, value) pairs in the order of the ``--grid`` options."""

    values: tuple[tuple[str, str], ...]

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.values]

    @property
    def name(self) -> str:
        """Its directory name: ``key=value`` joined by ``__``, odd characters as ``-``."""
        return "__".join(re.sub(r"[^A-Za-z0-9._=+-]", "-", o) for o in self.overrides) or "run"


def _split_values(text: str) -> list[str]:
    """``0.1,0.2`` → ['0.1', '0.2']; commas inside [] or {} do not split (``[0,1],[2]``)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    return out


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """``key=v1,v2,...`` options → key → values, keys checked like ``--set``."""
    grid: dict[str, list[str]] = {}
    valid = set(known_keys())
    for item in items:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ConfigError(f"--grid {item!r}: expected key=v1,v2,..., e.g. agent.c_y=3,5")
        if key not in valid and not key.startswith(("world_options.", "variants.")):
            raise ConfigError(f"--grid {key}: unknown parameter (see `biodream params`)")
        if key in grid:
            raise ConfigError(f"--grid {key}: given twice (put all its values in one --grid)")
        values = _split_values(text)
        if any(v == "" for v in values):
            raise ConfigError(f"--grid {key}: empty value in {text!r}")
        if len(set(values)) != len(values):
            raise ConfigError(f"--grid {key}: repeated value in {text!r}")
        grid[key] = values
    return grid


def grid_points(grid: dict[str, list[str]]) -> list[GridPoint]:
    """The cartesian product, the last key varying fastest."""
    keys = list(grid)
    combos = itertools.product(*grid.values())
    return [GridPoint(tuple(zip(keys, combo, strict=True))) for combo in combos]


def sweep_configs(
    grid: dict[str, list[str]],
    preset: str = "authors",
    overrides: Sequence[str] = (),
    **fields: Any,
) -> dict[GridPoint, Config]:
    """Each grid point's Config: preset → ``fields`` → ``overrides`` → the point's values."""
    fixed = {o.partition("=")[0].strip() for o in overrides}
    both = sorted(fixed & set(grid))
    if both:
        raise ConfigError(f"{', '.join(both)}: given both in --grid and in --set")
    configs: dict[GridPoint, Config] = {}
    names: dict[str, GridPoint] = {}
    for point in grid_points(grid):
        if point.name in names:
            raise ConfigError(
                f"grid points {names[point.name].overrides} and {point.overrides} "
                f"would share the directory {point.name}"
            )
        names[point.name] = point
        try:
            configs[point] = resolve(preset, [*overrides, *point.overrides], **fields)
        except ConfigError as err:
            raise ConfigError(f"grid point {point.name}: {err}") from None
    return configs


def check_config(cfg: Config, where: str = "") -> None:
    """What training would refuse, refused before anything is made: no game (or a
    ``--record`` beyond the games), a size over the memory limit, an unknown world or
    world option; one line, ``where`` first."""
    from biodream.run.training import check_plan, check_sizes
    from biodream.worlds import WorldError, check_world

    try:
        check_plan(cfg)
        check_sizes(cfg)
        check_world(cfg.world, cfg.world_options)
    except (RunError, WorldError) as err:
        raise type(err)(f"{where}{err}") from None


SWEEP_LOCK = ".sweep.lock"
"""Held in a sweep's folder while it trains (freed when the process dies)."""


def run_sweep(
    grid: dict[str, list[str]],
    out: Path,
    preset: str = "authors",
    overrides: Sequence[str] = (),
    jobs: int = 1,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    tensorboard: Path | None = None,
    **fields: Any,
) -> str:
    """Train every grid point into ``out/<point.name>/`` (skipping what is done), then
    write ``out/summary.csv``. ``fields`` are Config fields (world, realizations, games,
    seed, device, dtype). Returns the summary table (:func:`summarize`)."""
    out = Path(out)
    configs = sweep_configs(grid, preset, overrides, **fields)
    for point, cfg in configs.items():  # every point checked before any folder is made
        check_config(cfg, f"grid point {point.name}: " if point.overrides else "")
    busy = f"{out}: another `biodream sweep` is running on this folder; wait for it to end"
    with locked_folder(out, SWEEP_LOCK, busy):  # two sweeps would split the points
        by_name = {p.name: cfg for p, cfg in configs.items()}
        tasks, skipped = plan_tasks(by_name, {name: out / name for name in by_name}, jobs)
        if progress:
            print(
                f"sweep: {len(configs)} point(s), {len(tasks)} training run(s), "
                f"{skipped} point(s) already done",
                flush=True,
            )
        try:
            parallel.run_tasks(tasks, jobs, progress, backend, address, tensorboard)
        except parallel.TaskError as err:
            raise ExperimentError(str(err)) from err
        return summarize(grid, out)


def summarize(grid: dict[str, list[str]], out: Path) -> str:
    """The final reward and AUC (mean ± sem over realizations) of each grid point, as an
    aligned text table; also written as ``out/summary.csv``."""
    out = Path(out)
    keys = list(grid)
    head = [*keys, "realizations", "games", "final_mean", "final_sem", "auc_mean", "auc_sem"]
    rows, shown = [], []
    for point in grid_points(grid):
        m = stats.load_metrics(out / point.name)
        values = [v for _, v in point.values]
        final = stats.mean_sem(stats.final_reward(m))
        area = stats.mean_sem(stats.auc(m))
        rows.append([*values, m.n_realizations, m.n_games, *final, *area])
        shown.append([*values, str(m.n_realizations), str(m.n_games), _pm(*final), _pm(*area)])
    f = io.StringIO()
    w = csv.writer(f, lineterminator="\n")
    w.writerow(head)
    w.writerows(["" if isinstance(c, float) and math.isnan(c) else c for c in r] for r in rows)
    write_text(out / "summary.csv", f.getvalue())
    table = [[*keys, "R", "games", "final reward", "AUC"], *shown]
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append(
        f"(final: mean of each realization's last {stats.FINAL_GAMES} games; "
        f"AUC: mean of {stats.BLOCK}-game blocks; ± standard error over realizations)"
    )
    return "\n".join(lines)


def _pm(mean: float, sem: float) -> str:
    if math.isnan(mean):
        return "-"
    return f"{mean:+.3f}" + ("" if math.isnan(sem) else f" ± {sem:.3f}")

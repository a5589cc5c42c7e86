"""The paper's figure panels, drawn from saved runs (metrics.csv, config.json, records).

The frame panels (``dream_frames``, ``perception``) also :func:`replay` a run's recorded
actions in a fresh emulator of its world, to show the real frames next to the dreamed ones.
Each figure function takes a :class:`~biodream.experiments.panels.Panel` and the panel's output
directory (``out/<condition-slug>/`` per condition, see
:func:`biodream.experiments.runner.run_panel`)
and writes ``out/<panel>.png`` and ``out/<panel>.pdf``.  :func:`draw_panel` dispatches by
``Panel.plot``:

- ``curves``: reward per game vs interactions (units of 5,000), per condition the mean
  (dashed), standard error (shaded), 80th percentile (solid) and each realization (thin);
  dreaming orange, planning green, baseline black, a model freeze as a blue dashed line.
- ``final_vs_nfut``: final reward (last 250 games, mean ± s.e.m.) vs n_fut; dreaming as a
  horizontal band.
- ``raster``: one dream: spikes of agent and model, the policy π and one predicted ξ.
- ``dream_frames``: real frames (top) and frames drawn from the model's ξ in a dream.
- ``perception``: one real frame and the ξ_in the networks receive.
- ``planning``: real world variables and the n_fut-step predictions made along them.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402

from biodream.core.config import Config, load_config  # noqa: E402
from biodream.experiments import curve_stats as stats  # noqa: E402
from biodream.experiments.panels import Panel, condition_dirs
from biodream.experiments.registry import get_panel  # noqa: E402
from biodream.run.safe_io import RunError, load_npz, save_figure  # noqa: E402

if TYPE_CHECKING:
    from biodream.worlds.base import World

DREAMING, PLANNING, BASELINE, FREEZE = "tab:orange", "tab:green", "black", "tab:blue"
"""The paper's colours."""
REAL_OFFSET, DREAM_OFFSET = 30, 10
"""Frames are taken this many agent steps after the start-up (real) or warm-up (dream),
or as late as the episode allows: in Pong the ball is served only after some steps."""


class FigureError(ValueError):
    """A panel that cannot be drawn from what is on disk."""


# --------------------------------------------------------------------------- reading runs


def run_config(cond_dir: Path) -> Config:
    """The config of a condition directory (of its first part when split)."""
    parts = [p for p in stats.run_parts(Path(cond_dir)) if (p / "config.json").exists()]
    if not parts:
        raise FigureError(f"{cond_dir}: no config.json (nor part*/config.json)")
    return load_config(str(parts[0] / "config.json"))


def held_realizations(cond_dir: Path) -> list[int]:
    """The realizations a condition's runs hold (itself or its ``part<k>/`` runs), sorted."""
    runs = [p for p in stats.condition_runs(Path(cond_dir)) if (p / "config.json").exists()]
    cfgs = [load_config(str(p / "config.json")) for p in runs]
    return sorted(
        r for c in cfgs for r in range(c.realization_offset, c.realization_offset + c.realizations)
    )


def kind(cfg: Config) -> str:
    """``planning``, ``dreaming`` or ``baseline``: what a condition adds to awake learning."""
    if cfg.phases.n_fut > 0:
        return "planning"
    return "dreaming" if cfg.phases.n_dreams > 0 else "baseline"


_COLOURS = {"planning": PLANNING, "dreaming": DREAMING, "baseline": BASELINE}


class NoRecord(FigureError):
    """No record of the kind asked for (a damaged one is a plain :class:`FigureError`)."""


class Record(dict):
    """A record's arrays; a missing one is a :class:`FigureError` naming the file."""

    path: Path = Path()

    def __missing__(self, key: str):
        raise FigureError(f"{self.path}: damaged record (no {key!r})")


def load_record(cond_dir: Path, what: str, game: int | None = None) -> Record:
    """``records/<what>_<G>.npz`` of the part holding realization 0 (latest G if None),
    read by :func:`biodream.run.safe_io.load_npz` (bounded, regular files only); a name that
    is not ``<what>_<integer>.npz`` is not a record."""
    pattern = re.compile(rf"{what}_(\d+)\.npz")
    for part in stats.run_parts(Path(cond_dir)):
        cfg_path = part / "config.json"
        if cfg_path.exists() and load_config(str(cfg_path)).realization_offset != 0:
            continue
        files = {
            int(m.group(1)): p
            for p in (part / "records").glob(f"{what}_*.npz")
            if (m := pattern.fullmatch(p.name))
        }
        if game is not None:
            files = {g: p for g, p in files.items() if g == game}
        if files:
            path = files[max(files)]
            try:
                data = Record(load_npz(path))
            except RunError as err:
                raise FigureError(str(err)) from None
            data.path = path
            data["game"] = np.array(max(files))
            return data
    want = f"{what}_{game}" if game is not None else f"{what}_<G>"
    raise NoRecord(
        f"{cond_dir}: no records/{want}.npz (the run needs --set record=[G], G a game that "
        "had a dream)"
    )


def lead_in(action: np.ndarray) -> int:
    """Steps before the agent first acted (start-up or warm-up): leading ``-1`` actions."""
    acted = np.flatnonzero(np.asarray(action) >= 0)
    return int(acted[0]) if acted.size else len(action)


def _make_world(cfg: Config) -> World:
    """A fresh world of the run's kind (frames, labels); seeded with the run's seed."""
    from biodream.worlds import make_world

    return make_world(cfg.world, cfg.seed, **cfg.world_options)


def _world_or_none(cfg: Config) -> World | None:
    try:
        return _make_world(cfg)
    except Exception as err:  # labels only: draw without them
        warnings.warn(f"cannot make world {cfg.world!r} ({err}); generic labels", stacklevel=2)
        return None


def replay(world: World, actions: np.ndarray, steps: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Real frames and ξ of ``world`` driven by recorded ``actions`` (-1 → NOOP).

    Returns ``steps + 1`` frames (fewer if the episode ends) and their ξ (n, D).  The world
    is fresh, so this is a real game played with the recorded actions, not a copy of the
    recorded game.
    """
    xi = [world.reset()]
    frames = [world.frame()]
    for a in np.asarray(actions)[:steps]:
        x, _, over = world.step(max(int(a), 0))
        xi.append(x)
        frames.append(world.frame())
        if over:
            break
    return frames, np.array(xi, float)


def real_frames(
    world: World, game: dict[str, np.ndarray] | None, actions: np.ndarray, steps: int
) -> tuple[list[np.ndarray], np.ndarray]:
    """The recorded game's own frames and ξ (realization 0) when the record holds them
    (``frame``), else a fresh game replayed with its actions (:func:`replay`)."""
    if game is not None and "frame" in game:
        return list(game["frame"][: steps + 1]), np.asarray(game["xi"][: steps + 1, 0], float)
    return replay(world, actions, steps)


# --------------------------------------------------------------------------- drawing helpers


def save(fig: Any, base: Path, root: Path | None = None) -> list[Path]:
    """Write ``base.png`` and ``base.pdf``, following no link
    (:func:`biodream.run.safe_io.save_figure`, folders checked from ``root``); closes the figure."""
    base = Path(base)
    paths = [base.with_suffix(".png"), base.with_suffix(".pdf")]
    try:
        save_figure(fig, paths[0], root, dpi=150, bbox_inches="tight")
        save_figure(fig, paths[1], root, bbox_inches="tight")
    finally:
        plt.close(fig)
    return paths


def _shade(colour: str, i: int, n: int) -> tuple[float, float, float]:
    """The i-th of n shades of a colour (darkest first) for conditions of one kind."""
    rgb = np.array(to_rgb(colour))
    mix = 0.6 * i / max(n, 1)
    return tuple(rgb + (1 - rgb) * mix)  # type: ignore[return-value]


def condition_colours(cfgs: dict[str, Config]) -> dict[str, Any]:
    kinds = {label: kind(c) for label, c in cfgs.items()}
    out: dict[str, Any] = {}
    for k in set(kinds.values()):
        labels = [lbl for lbl in cfgs if kinds[lbl] == k]
        for i, lbl in enumerate(labels):
            out[lbl] = _shade(_COLOURS[k], i, len(labels))
    return out


def reward_curve(ax: Any, x: np.ndarray, y: np.ndarray, colour: Any, label: str) -> None:
    """One condition: each realization (thin), mean (dashed), s.e.m. (shaded), 80th pct."""
    for row in y:
        ax.plot(x, row, color=colour, lw=0.5, alpha=0.3)
    mean = y.mean(axis=0)
    if len(y) > 1:
        sem = y.std(axis=0, ddof=1) / np.sqrt(len(y))
        ax.fill_between(x, mean - sem, mean + sem, color=colour, alpha=0.25, lw=0)
    ax.plot(x, mean, color=colour, ls="--", lw=1.5, label=f"{label}: mean")
    ax.plot(x, np.percentile(y, 80, axis=0), color=colour, lw=1.5, label=f"{label}: 80th pct")


def _present(panel: Panel, run_dir: Path) -> dict[str, Path]:
    dirs = condition_dirs(panel, run_dir)
    found = {k: d for k, d in dirs.items() if stats.run_parts(d)}
    missing = [k for k in dirs if k not in found]
    if not found:
        raise FigureError(f"{run_dir}: none of {panel.name}'s runs ({', '.join(dirs)}) found")
    if missing:
        warnings.warn(f"{panel.name}: no run yet for {', '.join(missing)}", stacklevel=2)
    return found


def _single(panel: Panel, run_dir: Path) -> Path:
    return next(iter(_present(panel, run_dir).values()))


# --------------------------------------------------------------------------- figures


def _finish(fig: Any, ax: Any, panel: Panel, run_dir: Path) -> list[Path]:
    """Title, legend, and ``run_dir/<panel>.png`` / ``.pdf`` of a comparison panel."""
    ax.set_title(panel.title, fontsize=8)
    ax.legend(fontsize=7, frameon=False)
    return save(fig, Path(run_dir) / panel.name)


def plot_curves(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 2C-E, 3C, Pong pixels, 4A: reward vs interactions, one curve set per condition."""
    dirs = _present(panel, run_dir)
    cfgs = {k: run_config(d) for k, d in dirs.items()}
    colours = condition_colours(cfgs)
    fig, ax = plt.subplots(figsize=(5.0, 3.5), layout="constrained")
    for label, d in dirs.items():
        x, y, _ = stats.block_curve(stats.load_metrics(d))
        reward_curve(ax, x, y, colours[label], label)
    for f in sorted({c.model.freeze_after for c in cfgs.values() if c.model.freeze_after}):
        ax.axvline(f / stats.INTERACTION_UNIT, color=FREEZE, ls="--", lw=1.2, label="model frozen")
    if panel.extra.ylim:
        ax.set_ylim(*panel.extra.ylim)
    ax.set_xlabel(f"interactions (x {stats.INTERACTION_UNIT:,})")
    ax.set_ylabel(f"reward per game (mean of {stats.BLOCK})")
    return _finish(fig, ax, panel, run_dir)


def plot_study(panel: Panel, run_dir: Path) -> list[Path]:
    """A study of many conditions (a screening or a confirmation): left, the realization-mean
    block curve of each (its s.e.m. shaded, one colour each, the controls thicker); right,
    each realization's AUC from the panel's ``first_game`` (dots) and the condition's mean
    (bar), a single control's mean dashed. Unfinished runs are drawn and labelled as such."""
    dirs = _present(panel, run_dir)
    first = panel.extra.get("first_game", stats.BLOCK)
    pairs = stats.contrast_pairs(panel.extra.control or [], list(dirs))
    controls = {c for _, c in pairs}
    cmap = plt.get_cmap("tab10" if len(dirs) <= 10 else "tab20")
    colours = [cmap(i) for i in range(cmap.N)]
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(9.0, 3.8), layout="constrained", width_ratios=(3, 2)
    )
    labels = list(dirs)
    names = []
    for i, label in enumerate(labels):
        m = stats.load_metrics(dirs[label])
        games = run_config(dirs[label]).games
        names.append(label if m.n_games >= games else f"{label} ({m.n_games}/{games} games)")
        x, y, _ = stats.block_curve(m)
        c = colours[i % len(colours)]
        mean = y.mean(axis=0)
        if len(y) > 1:
            sem = y.std(axis=0, ddof=1) / np.sqrt(len(y))
            ax.fill_between(x, mean - sem, mean + sem, color=c, alpha=0.15, lw=0)
        ax.plot(x, mean, color=c, lw=2.0 if label in controls else 1.3, label=names[-1])
        if stats.has_blocks_from(m.n_games, first):
            a = stats.auc(m, first_game=first)
            rng = np.random.default_rng(i)
            bx.scatter(a, i + rng.uniform(-0.15, 0.15, a.size), color=c, s=10, zorder=3)
            bx.plot([a.mean()] * 2, [i - 0.3, i + 0.3], color=c, lw=2.5)
            if controls == {label}:
                bx.axvline(a.mean(), color=c, ls="--", lw=1.0)
    if panel.extra.ylim:
        ax.set_ylim(*panel.extra.ylim)
    ax.set_xlabel(f"interactions (x {stats.INTERACTION_UNIT:,})")
    ax.set_ylabel(f"reward per game (mean of {stats.BLOCK}, over realizations)")
    ax.legend(fontsize=6, frameon=False, ncol=2)
    bx.set_yticks(range(len(labels)), names, fontsize=6)
    bx.invert_yaxis()
    bx.set_xlabel(f"AUC per realization (blocks from game {first})")
    fig.suptitle(panel.title, fontsize=8)
    return save(fig, Path(run_dir) / panel.name)


def plot_sweep(panel: Panel, run_dir: Path) -> list[Path]:
    """A grid of conditions (the ``learner-sweep`` panel): :func:`plot_study`'s figure, and
    ``<panel>-grid.png/.pdf``: the mean AUC from ``first_game`` of each cell (rows and
    columns from ``extra.grid``: label → [row value, column value]), its s.e.m. and the
    number of finished realizations written in the cell; a cell without a run is blank."""
    paths = plot_study(panel, run_dir)
    dirs = _present(panel, run_dir)
    first = panel.extra.get("first_game", stats.BLOCK)
    grid = panel.extra.grid or {}
    rows = sorted({v[0] for v in grid.values()})
    cols = list(dict.fromkeys(v[1] for v in grid.values()))  # named columns: as declared
    if not any(isinstance(c, str) for c in cols):
        cols = sorted(cols)
    mean = np.full((len(rows), len(cols)), np.nan)
    text = [["" for _ in cols] for _ in rows]
    for label, (r, c) in grid.items():
        if label not in dirs:
            continue
        m = stats.load_metrics(dirs[label])
        if not stats.has_blocks_from(m.n_games, first):
            continue
        a = stats.auc(m, first_game=first)
        i, j = rows.index(r), cols.index(c)
        mean[i, j] = a.mean()
        sem = a.std(ddof=1) / np.sqrt(a.size) if a.size > 1 else 0.0
        text[i][j] = f"{a.mean():+.2f}\n±{sem:.2f}\nn={a.size}"
    fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2.0, 0.9 * len(rows) + 1.5),
                           layout="constrained")  # fmt: skip
    im = ax.imshow(mean, cmap="viridis", aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            ax.text(j, i, text[i][j], ha="center", va="center", fontsize=7, color="w")
    ax.set_xticks(range(len(cols)), [c if isinstance(c, str) else f"{c:g}" for c in cols],
                  fontsize=6 if any(isinstance(c, str) for c in cols) else None)  # fmt: skip
    ax.set_yticks(range(len(rows)), [f"x{r:g}" for r in rows])
    ylab, xlab = panel.extra.grid_axes or ["rows", "columns"]
    ax.set_xlabel(xlab)
    ax.set_ylabel(ylab)
    fig.colorbar(im, ax=ax, label=f"AUC from game {first} (mean over realizations)")
    ax.set_title(panel.title, fontsize=7)
    return paths + save(fig, Path(run_dir) / f"{panel.name}-grid")


def plot_final_vs_nfut(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 3D: final reward vs n_fut (s.e.m. bars); dreaming (n_fut = 0) as a band."""
    dirs = _present(panel, run_dir)
    fig, ax = plt.subplots(figsize=(4.5, 3.5), layout="constrained")
    points = []
    for label, d in dirs.items():
        cfg = run_config(d)
        mean, sem = stats.mean_sem(stats.final_reward(stats.load_metrics(d)))
        sem0 = 0.0 if np.isnan(sem) else sem
        if cfg.phases.n_fut > 0:
            points.append((cfg.phases.n_fut, mean, sem0))
        else:
            colour = _COLOURS[kind(cfg)]
            ax.axhspan(mean - sem0, mean + sem0, color=colour, alpha=0.25, lw=0)
            ax.axhline(mean, color=colour, ls="--", lw=1.2, label=label)
    if points:
        n, m, s = map(np.array, zip(*sorted(points), strict=True))
        ax.errorbar(n, m, yerr=s, color=PLANNING, marker="o", capsize=3, label="planning")
        ax.set_xscale("log", base=2)
        ax.set_xticks(n, [str(int(v)) for v in n])
    ax.set_xlabel(r"$n_{fut}$")
    ax.set_ylabel(f"final reward (last {stats.FINAL_GAMES} games)")
    return _finish(fig, ax, panel, run_dir)


def plot_raster(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 2B: one dream of realization 0: spikes (agent top, model bottom), π and ξ_k."""
    d = _single(panel, run_dir)
    cfg = run_config(d)
    rec = load_record(d, "dream")
    world = _world_or_none(cfg)
    k = panel.extra.xi_index or 0
    warm = lead_in(rec["action"][:, 0])
    fig, axes = plt.subplots(2, 2, figsize=(9, 5), sharex=True, layout="constrained")
    for ax, mod in zip(axes[:, 0], ("agent", "model"), strict=True):
        spikes = rec[f"{mod}.s"][:, 0, :] > 0.5
        t, n = np.nonzero(spikes)
        ax.plot(t, n, "|", color="black", ms=3, mew=0.8)
        ax.set_ylim(-0.5, spikes.shape[1] - 0.5)
        ax.set_ylabel(f"{mod} neuron")
    pi = rec["agent.pi"][:, 0, :]
    names = world.spec.action_names if world else tuple(f"a{j}" for j in range(pi.shape[1]))
    for j in range(pi.shape[1]):
        axes[0, 1].plot(np.arange(len(pi)), pi[:, j], label=f"p({names[j]})")
    axes[0, 1].set_ylabel(r"policy $\pi$")
    axes[0, 1].legend(fontsize=7, frameon=False)
    xi = rec["xi"][:, 0, k]
    xi_name = world.spec.xi_names[k] if world else f"xi[{k}]"
    axes[1, 1].plot(np.arange(len(xi)), xi, color=DREAMING)
    axes[1, 1].set_ylabel(f"predicted {xi_name}")
    for ax in axes.flat:
        ax.axvline(warm, color="gray", ls=":", lw=1)
    for ax in axes[1]:
        ax.set_xlabel("dream step (ms)")
    fig.suptitle(
        f"{panel.title} (game {int(rec['game'])}, warm-up until the dotted line)", fontsize=8
    )
    return save(fig, Path(run_dir) / panel.name)


def _show(ax: Any, frame: np.ndarray, title: str) -> None:
    ax.imshow(frame, cmap="gray" if frame.ndim == 2 else None, interpolation="nearest")
    ax.set_title(title, fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])


def plot_dream_frames(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 1D, 2A, 4B: real frames (top) and frames drawn from a dream's predicted ξ."""
    d = _single(panel, run_dir)
    cfg = run_config(d)
    dream = load_record(d, "dream")
    world = _make_world(cfg)
    n = panel.extra.n_frames or 3
    t_dream = max(0, min(lead_in(dream["action"][:, 0]) + DREAM_OFFSET, len(dream["xi"]) - n))
    try:
        game = load_record(d, "game", int(dream["game"]))
        actions = game["action"][:, 0]
    except FigureError:
        game, actions = None, np.zeros(cfg.phases.T_startup + cfg.phases.T, int)
    t_real = max(0, min(lead_in(actions) + REAL_OFFSET, len(actions) + 1 - n))
    frames, _ = real_frames(world, game, actions, t_real + n)
    t_real = max(0, min(t_real, len(frames) - n))
    fig, axes = plt.subplots(2, n, figsize=(2.2 * n, 5), squeeze=False, layout="constrained")
    for i in range(n):
        _show(axes[0, i], frames[t_real + i], f"real, step {t_real + i}")
        drawn = world.draw(dream["xi"][t_dream + i, 0])
        _show(axes[1, i], drawn, f"dream, step {t_dream + i}")
    fig.suptitle(panel.title, fontsize=8)
    return save(fig, Path(run_dir) / panel.name)


def plot_perception(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 1C: one real frame and the world state ξ_in = (ξ - offset) / scale it gives."""
    d = _single(panel, run_dir)
    cfg = run_config(d)
    world = _make_world(cfg)
    try:
        game = load_record(d, "game")
    except NoRecord:  # none: a fresh game of NOOPs (a damaged one is an error)
        game = None
    if game is not None:
        actions = np.asarray(game["action"])
        xi = np.asarray(game["xi"])
        if actions.ndim != 2 or xi.ndim != 3 or xi.shape[-1] != len(world.spec.xi_names):
            raise FigureError(f"{game.path}: damaged record (action/xi of the wrong shape)")
        actions = actions[:, 0]
    else:
        actions = np.zeros(cfg.phases.T_startup + cfg.phases.T, int)
    t = min(lead_in(actions) + REAL_OFFSET, len(actions))
    frames, xi = real_frames(world, game, actions, t)
    t = min(t, len(frames) - 1)
    spec = world.spec
    xi_in = (xi[t] - spec.xi_offset) / spec.xi_scale
    fig, (a0, a1) = plt.subplots(
        1, 2, figsize=(8, 3.5), width_ratios=(1, 1.4), layout="constrained"
    )
    _show(a0, frames[t], f"real frame, step {t}")
    a1.bar(np.arange(len(xi_in)), xi_in, color="gray")
    if len(xi_in) <= 8:
        a1.set_xticks(np.arange(len(xi_in)), spec.xi_names, fontsize=7)
        for j, v in enumerate(xi[t]):
            a1.text(j, xi_in[j], f"{v:g}", ha="center", va="bottom", fontsize=7)
    else:
        a1.set_xlabel("world variable")
    a1.set_ylabel(r"$\xi_{in}$ (network input)")
    a1.set_title(f"what the network perceives (D = {len(xi_in)})", fontsize=7)
    fig.suptitle(panel.title, fontsize=8)
    return save(fig, Path(run_dir) / panel.name)


def plot_planning(panel: Panel, run_dir: Path) -> list[Path]:
    """Fig 3B: real ξ_k over one game (gray) and every n_fut-step plan made along it."""
    d = _single(panel, run_dir)
    cfg = run_config(d)
    rec = load_record(d, "game")
    if "plan.t" not in rec:
        raise FigureError(f"{d}: the game record has no plans (run with phases.n_fut > 0)")
    world = _world_or_none(cfg)
    xi, pt, pxi = rec["xi"][:, 0, :], rec["plan.t"], rec["plan.xi"][:, 0]
    ks = range(min(xi.shape[1], 4))
    fig, axes = plt.subplots(
        len(ks), 1, figsize=(7, 1.8 * len(ks)), sharex=True, squeeze=False, layout="constrained"
    )
    for ax, k in zip(axes[:, 0], ks, strict=True):
        ax.plot(np.arange(len(xi)), xi[:, k], color="gray", lw=1.5, label="real")
        for p, t0 in enumerate(pt):
            steps = int(t0) + np.arange(pxi.shape[1])
            ax.plot(
                steps,
                pxi[p, :, k],
                color=PLANNING,
                lw=1,
                marker=".",
                ms=3,
                label="predicted" if p == 0 else None,
            )
        ax.set_ylabel(world.spec.xi_names[k] if world else f"xi[{k}]", fontsize=7)
    axes[0, 0].legend(fontsize=7, frameon=False)
    axes[-1, 0].set_xlabel("step of the game")
    fig.suptitle(f"{panel.title} (n_fut = {pxi.shape[1] - 1}, game {int(rec['game'])})", fontsize=8)
    return save(fig, Path(run_dir) / panel.name)


PLOTS = {
    "curves": plot_curves,
    "study": plot_study,
    "sweep": plot_sweep,
    "final_vs_nfut": plot_final_vs_nfut,
    "raster": plot_raster,
    "dream_frames": plot_dream_frames,
    "perception": plot_perception,
    "planning": plot_planning,
}
"""``Panel.plot`` → figure function(panel, run_dir) -> [png, pdf]."""


def draw_panel(panel_name: str | Panel, run_dir: Path) -> list[Path]:
    """Draw panel ``panel_name`` (a name or a :class:`Panel`) from the saved runs under
    ``run_dir``; returns the files."""
    panel = get_panel(panel_name) if isinstance(panel_name, str) else panel_name
    if panel.plot not in PLOTS:
        raise FigureError(f"{panel.name}: unknown plot {panel.plot!r} (valid: {', '.join(PLOTS)})")
    return PLOTS[panel.plot](panel, Path(run_dir))


def plot_run(run_dir: Path) -> Path:
    """``reward.png`` of one run: block means of the reward (blocks of up to 50 games)."""
    run_dir = Path(run_dir)
    m = stats.load_metrics(run_dir)
    block = max(1, min(stats.BLOCK, m.n_games // 5 or 1))
    x, y, _ = stats.block_curve(m, block)
    cfg = run_config(run_dir)
    fig, ax = plt.subplots(figsize=(5.0, 3.5), layout="constrained")
    colour = condition_colours({"run": cfg})["run"]
    reward_curve(ax, x, y, colour, f"{kind(cfg)} ({m.reward.shape[0]} realizations)")
    ax.set_xlabel(f"interactions (x {stats.INTERACTION_UNIT:,})")
    ax.set_ylabel(f"reward per game (mean of {block})")
    ax.set_title(f"{cfg.world}: {run_dir.name}", fontsize=8)
    ax.legend(fontsize=7, frameon=False)
    path = run_dir / "reward.png"
    try:
        save_figure(fig, path, run_dir, dpi=120)
    finally:
        plt.close(fig)
    return path

"""The Python API for notebooks and scripts: the few names ``import biodream`` exports.

::

    import biodream

    cfg = biodream.resolve("authors", ["inputs.code=population"], world="pong-ram", games=200)
    run = biodream.train(cfg, "runs/nb")          # a Run: path, config, metrics, plot
    run                                            # Run('runs/nb': pong-ram, 1 x 200 games, done)
    run.metrics.reward                             # (realizations, games) array
    run.plot()                                     # runs/nb/reward.png
    env = run.dream_env(realization=0)             # its world model as a gymnasium.Env

Everything here is what the ``biodream`` command calls (``train``, ``figure``, ``compare``);
docs/api.md shows it end to end.
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biodream.core.config import Config

if TYPE_CHECKING:
    from biodream.experiments.curve_stats import RunMetrics
    from biodream.interop.dream_env import DreamEnv


@dataclass(frozen=True, repr=False)
class Run:
    """A run directory (``biodream train --out``), read on demand."""

    path: Path
    config: Config

    def __repr__(self) -> str:
        """One line: the folder, its world, realizations x games and its state (done,
        running, stopped after k games, not started), never the whole config."""
        c = self.config
        return (
            f"Run({str(self.path)!r}: {c.world}, {c.realizations} x {c.games} games, {self.state})"
        )

    @property
    def state(self) -> str:
        """``done``, ``running`` (a process holds its lock), ``stopped after k of G games``
        (its last checkpoint) or ``not started``: a quick look at the folder."""
        from biodream.run.directory import being_written, checkpoint_games, run_finished

        if run_finished(self.path):
            return "done"
        try:
            if being_written(self.path):
                return "running"
        except OSError:
            pass
        k = checkpoint_games(self.path)
        if k < 0:
            return "damaged checkpoint"
        return f"stopped after {k} of {self.config.games} games" if k else "not started"

    @property
    def metrics(self) -> RunMetrics:
        """metrics.csv as (realizations, games) arrays: ``.reward``, ``.interactions``,
        ``.columns[name]`` for every column (read afresh each time: a running run grows)."""
        from biodream.experiments.curve_stats import load_metrics

        return load_metrics(self.path)

    @property
    def done(self) -> bool:
        """All games played (the checkpoint and metrics.csv back ``DONE``)."""
        from biodream.run.directory import run_finished

        return run_finished(self.path)

    def block_means(self, block: int = 50) -> tuple[Any, Any]:
        """(x, y): x the interactions (in units of 5,000) at the end of each block of
        ``block`` games, y (realizations, blocks) the block means of the reward."""
        from biodream.experiments.curve_stats import block_curve

        x, y, _ = block_curve(self.metrics, block)
        return x, y

    def plot(self) -> Path:
        """Draw ``reward.png`` (block means, each realization and their mean); its path."""
        from biodream.experiments.figures import plot_run

        return plot_run(self.path)

    def dream_env(self, realization: int = 0, **kwargs: Any) -> DreamEnv:
        """The trained world model of one realization as a ``gymnasium.Env``
        (:class:`biodream.interop.dream_env.DreamEnv`; keyword arguments go to it)."""
        from biodream.interop.dream_env import DreamEnv

        return DreamEnv(self.path, realization, **kwargs)


def load_run(run_dir: Path | str) -> Run:
    """The run in ``run_dir`` (its config.json validated; a bad one is a one-line error)."""
    from biodream.run.directory import read_config

    path = Path(run_dir)
    return Run(path, read_config(path))


def interactive() -> bool:
    """Whether a person watches this process's output: stderr is a terminal, or this is a
    Jupyter kernel. False under pytest, a pipe, a file, a batch job."""
    shell = sys.modules.get("IPython")
    if shell is not None:
        try:
            ip = shell.get_ipython()  # type: ignore[attr-defined]
        except Exception:  # noqa: BLE001 - an odd IPython: ask the terminal
            ip = None
        if ip is not None and type(ip).__name__ == "ZMQInteractiveShell":
            return True
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed
        return False


class NoStepWarning:
    """``on_rows`` check: one line on stderr, once per run, for the first game that ended
    before the agent's first step (an episode the start-up frames ended: the agent learns
    nothing from it)."""

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.warned = False

    def __call__(self, rows: list[dict]) -> None:
        if self.warned:
            return
        idle = [r for r in rows if str(r.get("steps", "")).strip() in ("0", "0.0")]
        if not idle:
            return
        self.warned = True
        r = idle[0]
        n = self.cfg.phases.T_startup
        print(
            f"biodream: warning: game {r['game']} (realization {r['realization']}) ended "
            f"before the agent's first step: its episode ended within the {n} start-up frames "
            "(phases.T_startup); give --set phases.T_startup=0 (or fewer)",
            file=sys.stderr,
        )


class _Bar:
    """A ``tqdm.auto`` bar (a widget in a notebook, text in a terminal) of the games,
    driven by ``on_rows``: total = the run's games, the reward's running mean (50 games)."""

    def __init__(self, cfg: Config, name: str):
        self.cfg, self.name = cfg, name
        self.bar: Any = None
        self.recent: deque[float] = deque(maxlen=50)

    def __call__(self, rows: list[dict]) -> None:
        if not rows:
            return
        game = int(rows[0]["game"])
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.cfg.games, initial=game, unit="game", desc=self.name)
        self.recent.append(sum(float(r["reward"]) for r in rows) / len(rows))
        self.bar.update(game + 1 - self.bar.n)
        self.bar.set_postfix(reward=f"{sum(self.recent) / len(self.recent):+.2f}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _all(*hooks: Callable[[list[dict]], None] | None) -> Callable[[list[dict]], None]:
    todo = [h for h in hooks if h is not None]

    def call(rows: list[dict]) -> None:
        for h in todo:
            h(rows)

    return call


def train(
    cfg: Config,
    out: Path | str,
    *,
    progress: bool | None = None,
    resume: bool = False,
    tensorboard: Path | str | None = None,
    plot: bool = True,
    threads: int | None = None,
    trust_pickle: bool = False,
    own_world: bool | None = None,
) -> Run:
    """Train ``cfg`` into ``out`` as ``biodream train --out`` does (a finished run is not
    trained again; ``resume=True`` continues a stopped one), optionally logging to
    TensorBoard under ``tensorboard/<out's name>``; draws reward.png; returns the Run.

    ``progress``: a progress bar of the games (``tqdm.auto``: a widget in Jupyter); None
    (the default) shows it where a person watches (a terminal, a notebook: see
    :func:`interactive`), not under pytest, a pipe or a batch job. ``threads``: torch's CPU
    threads while it trains, as ``biodream train --threads`` (None: 1, the command's
    default; the caller's setting is restored after). ``trust_pickle``: as
    ``--trust-pickle``. A game that ended before the agent's first step is reported in one
    line on stderr, as the command reports it.

    A ``gym:<module>:<EnvId>`` world is the caller's own: its module is imported from
    ``sys.path`` and the current folder, as ``python -m`` would; with ``resume=True`` it
    must be importable without the current folder, or already imported by the caller
    (:mod:`biodream.worlds.gym_world` says why). ``own_world`` says so explicitly (None:
    unless ``resume``): ``biodream train --resume --world ...`` names the world again."""
    import torch

    from biodream.run.training import train as _train
    from biodream.worlds.gym_world import user_named

    show = interactive() if progress is None else bool(progress)
    bar = _Bar(cfg, Path(out).name) if show else None
    logger = None
    if tensorboard is not None:
        from biodream.interop.tensorboard import TensorBoardLogger

        logger = TensorBoardLogger(Path(tensorboard) / Path(out).resolve().name, cfg, out)
    before = torch.get_num_threads()
    torch.set_num_threads(threads or 1)
    try:
        own = not resume if own_world is None else own_world
        with user_named(cfg.world if own else None):
            path = _train(
                cfg,
                Path(out),
                progress=False,  # the bar here is tqdm.auto's, fed by on_rows
                resume=resume,
                on_rows=_all(logger, NoStepWarning(cfg), bar),
                trust_pickle=trust_pickle,
            )
    finally:
        torch.set_num_threads(before)
        if bar is not None:
            bar.close()
        if logger is not None:
            logger.close()
    run = load_run(path)
    if plot:
        run.plot()
    return run

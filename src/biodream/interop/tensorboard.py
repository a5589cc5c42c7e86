"""Per-game metrics as TensorBoard scalars, under the names SB3 and CleanRL use.

One folder per run (``--tensorboard DIR`` → ``DIR/<run>/``); in it, the mean over the
realizations, and one subfolder per realization (``r0/``, ``r1/``, ...) with the same tags,
so that TensorBoard draws each realization and their mean on one chart. The global step
is the number of interactions with the real environment (agent steps, metrics.csv's
``interactions``: per realization in ``r<b>/``, their mean in the run's folder), as SB3's
``num_timesteps`` and CleanRL's ``global_step`` count environment steps.

========================  =====================================================
tag                       value (one per game)
========================  =====================================================
charts/episodic_return    the game's reward (CleanRL)
charts/episodic_length    agent steps of the game (CleanRL)
rollout/ep_rew_mean       mean reward of the last 100 games (SB3, window 100)
rollout/ep_len_mean       mean length of the last 100 games (SB3)
losses/entropy            mean policy entropy, nats (CleanRL's name)
losses/model_xi_error     RMS error of the world model's Δξ prediction
losses/model_r_error      RMS error of its reward prediction
charts/dream_return       Σ r̂ of the game's dreams (no point without dreams)
charts/agent_rate         agent spikes per neuron per step
charts/model_rate         world-model spikes per neuron per step
charts/game               the game's index
charts/SPS                agent steps per second of wall time since the logger
                          started (CleanRL: global_step / elapsed), per realization
                          (each realization of the batch takes as many); run folder only
time/fps                  the same, as SB3 names it (an integer, as SB3 writes it)
========================  =====================================================

With a config, the run's folder also holds its hyperparameters: the HPARAMS plugin's
table (every config.json entry, dotted) against ``charts/episodic_return``, and CleanRL's
``hyperparameters`` text. Hooked into :func:`biodream.run.training.train` through ``on_rows``.
"""

from __future__ import annotations

import csv
import json
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biodream.interop import need

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

    from biodream.core.config import Config

TAGS = {
    "reward": "charts/episodic_return",
    "steps": "charts/episodic_length",
    "entropy": "losses/entropy",
    "model_xi_error": "losses/model_xi_error",
    "model_r_error": "losses/model_r_error",
    "dream_return": "charts/dream_return",
    "agent_rate": "charts/agent_rate",
    "model_rate": "charts/model_rate",
    "game": "charts/game",
}
"""metrics.csv column → TensorBoard tag."""

WINDOW = 100
"""Games in SB3's rolling means (``stats_window_size``)."""

ROLLING = {"reward": "rollout/ep_rew_mean", "steps": "rollout/ep_len_mean"}


def flat_hparams(cfg: Config) -> dict[str, Any]:
    """config.json flattened to dotted keys with scalar values (lists and None as text)."""
    out: dict[str, Any] = {}

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, dict):
            for k in sorted(v):
                walk(f"{prefix}.{k}" if prefix else k, v[k])
        elif isinstance(v, (bool, int, float, str)):
            out[prefix] = v
        else:
            out[prefix] = json.dumps(v)

    walk("", cfg.model_dump(mode="json"))
    return out


def _num(v: Any) -> float | None:
    if v is None or isinstance(v, bool) or v == "":
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None


class TensorBoardLogger:
    """``on_rows`` callback writing ``log_dir`` (mean) and ``log_dir/r<b>`` (each realization).

    The writers open on the first rows. A resumed run (first game > 0) opens them with
    ``purge_step`` = the first replayed game's interactions, so the games replayed after the
    last checkpoint replace the events a killed run had written for them instead of
    doubling them; ``run_dir``'s metrics.csv then fills the rolling windows with the games
    before.
    """

    def __init__(
        self, log_dir: Path | str, cfg: Config | None = None, run_dir: Path | str | None = None
    ):
        self.log_dir = Path(log_dir)
        self.cfg = cfg
        self.run_dir = None if run_dir is None else Path(run_dir)
        self._tb = need("torch.utils.tensorboard", "tensorboard", "tensorboard")
        self.writers: dict[int | None, SummaryWriter] = {}
        self._window: dict[tuple[int, str], deque] = {}
        self._t0 = time.perf_counter()  # CleanRL's start_time: before the first game
        self._step0: float | None = None  # mean interactions before the first game logged

    def _writer(self, b: int | None, purge: int | None) -> SummaryWriter:
        if b not in self.writers:
            path = self.log_dir if b is None else self.log_dir / f"r{b}"
            self.writers[b] = self._tb.SummaryWriter(str(path), purge_step=purge)
        return self.writers[b]

    def _seed_windows(self, first_game: int) -> None:
        path = None if self.run_dir is None else self.run_dir / "metrics.csv"
        if path is None or not path.is_file():
            return
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if _num(row.get("game")) is not None and int(row["game"]) < first_game:
                    self._push(int(row["realization"]), row)

    def _push(self, b: int, row: dict) -> dict[str, float]:
        out = {}
        for col, tag in ROLLING.items():
            x = _num(row.get(col))
            if x is None:
                continue
            w = self._window.setdefault((b, col), deque(maxlen=WINDOW))
            w.append(x)
            out[tag] = float(np.mean(w))
        return out

    def _hparams(self, writer: SummaryWriter) -> None:
        if self.cfg is None:
            return
        from torch.utils.tensorboard.summary import hparams

        hp = flat_hparams(self.cfg)
        exp, ssi, sei = hparams(hp, {TAGS["reward"]: float("nan")})
        fw = writer._get_file_writer()
        for s in (exp, ssi, sei):
            fw.add_summary(s)
        table = "\n".join(f"|{k}|{v}|" for k, v in hp.items())
        writer.add_text("hyperparameters", "|param|value|\n|-|-|\n" + table)

    def __call__(self, rows: list[dict]) -> None:
        if not rows:
            return
        first = min(int(r["game"]) for r in rows)
        resumed = not self.writers and first > 0
        if not self.writers:
            if resumed:
                self._seed_windows(first)
            steps0 = [int(float(r["interactions"])) for r in rows]
            mean = self._writer(None, int(np.mean(steps0)) if resumed else None)
            if not resumed:
                self._hparams(mean)
        per_tag: dict[str, list[float]] = {}
        steps = []
        for row in rows:
            b, step = int(row["realization"]), int(float(row["interactions"]))
            w = self._writer(b, step if resumed else None)
            values = {tag: _num(row.get(col)) for col, tag in TAGS.items()}
            values.update(self._push(b, row))
            for tag, x in values.items():
                if x is None:
                    continue
                w.add_scalar(tag, x, step)
                per_tag.setdefault(tag, []).append(x)
            steps.append(step)
        mean_step = int(np.mean(steps))
        for tag, xs in per_tag.items():
            self.writers[None].add_scalar(tag, float(np.mean(xs)), mean_step)
        self._throughput(rows, mean_step)
        for w in self.writers.values():
            w.flush()

    def _throughput(self, rows: list[dict], mean_step: int) -> None:
        """charts/SPS and time/fps: agent steps (mean over the realizations) since the
        logger started, per second of wall time."""
        if self._step0 is None:  # the interactions before the first game logged
            before = [float(r["interactions"]) - (_num(r.get("steps")) or 0.0) for r in rows]
            self._step0 = float(np.mean(before))
        elapsed = time.perf_counter() - self._t0
        if elapsed <= 0:
            return
        sps = (mean_step - self._step0) / elapsed
        self.writers[None].add_scalar("charts/SPS", sps, mean_step)
        self.writers[None].add_scalar("time/fps", int(sps), mean_step)

    def close(self) -> None:
        for w in self.writers.values():
            w.close()
        self.writers = {}


def read_scalars(log_dir: Path | str) -> dict[str, dict[str, dict[int, float]]]:
    """Every scalar under ``log_dir`` as {folder: {tag: {step: value}}}, the folder relative
    to ``log_dir`` ("." for itself; tensorboard's EventAccumulator)."""
    ea_mod = need("tensorboard.backend.event_processing.event_accumulator", "tensorboard")
    out: dict[str, dict[str, dict[int, float]]] = {}
    root = Path(log_dir)
    for path in sorted(root.rglob("events.out.tfevents.*")):
        acc = ea_mod.EventAccumulator(str(path), size_guidance={ea_mod.SCALARS: 0})
        acc.Reload()
        folder = out.setdefault(str(path.parent.relative_to(root)), {})
        for tag in acc.Tags()["scalars"]:
            folder.setdefault(tag, {}).update({e.step: e.value for e in acc.Scalars(tag)})
    return out


def read_hparams(log_dir: Path | str) -> dict[str, Any]:
    """The hyperparameters written in ``log_dir`` (its own event files, the HPARAMS plugin)."""
    need("tensorboard", "tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    out: dict[str, Any] = {}
    for path in sorted(Path(log_dir).glob("events.out.tfevents.*")):
        acc = EventAccumulator(str(path))
        acc.Reload()
        for content in acc.PluginTagToContent("hparams").values():
            data = plugin_data_pb2.HParamsPluginData.FromString(content)
            if data.HasField("session_start_info"):
                for k, v in data.session_start_info.hparams.items():
                    kind = v.WhichOneof("kind")
                    out[k] = getattr(v, kind) if kind else None
    return out

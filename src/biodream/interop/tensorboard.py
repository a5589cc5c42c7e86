"""Per-game metrics as TensorBoard scalars, as SB3 and CleanRL log them.

Every numeric column of a ``metrics.csv`` row (reward, model_xi_error, model_r_error,
entropy, agent_rate, model_rate, dream_return, ...) becomes the scalar ``<column>/r<b>`` of
realization b at step = game; empty values (no dream yet) are skipped. Hooked into
:func:`biodream.training.train` through its ``on_rows`` callback.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from . import need

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

KEYS = ("realization", "seed", "game")
"""Columns that identify a row rather than measure the game."""


class TensorBoardLogger:
    """``on_rows`` callback writing one event file under ``log_dir``.

    The writer opens on the first rows; a resumed run (first game > 0) opens it with
    ``purge_step`` = that game, so the games replayed after the last checkpoint replace the
    events a killed run had written for them instead of doubling them.
    """

    def __init__(self, log_dir: Path | str):
        self.log_dir = Path(log_dir)
        self._tb = need("torch.utils.tensorboard", "tensorboard", "tensorboard")
        self.writer: SummaryWriter | None = None

    def __call__(self, rows: list[dict]) -> None:
        if not rows:
            return
        if self.writer is None:
            first = min(int(r["game"]) for r in rows)
            self.writer = self._tb.SummaryWriter(
                str(self.log_dir), purge_step=first if first > 0 else None
            )
        for row in rows:
            game, b = int(row["game"]), int(row["realization"])
            for k, v in row.items():
                if k in KEYS or v is None or isinstance(v, (str, bool)):
                    continue
                self.writer.add_scalar(f"{k}/r{b}", float(v), game)
        self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def read_scalars(log_dir: Path | str) -> dict[str, dict[int, float]]:
    """All scalars under ``log_dir`` as {tag: {step: value}} (tensorboard's EventAccumulator)."""
    ea_mod = need("tensorboard.backend.event_processing.event_accumulator", "tensorboard")
    out: dict[str, dict[int, float]] = {}
    for path in sorted(Path(log_dir).rglob("events.out.tfevents.*")):
        acc = ea_mod.EventAccumulator(str(path), size_guidance={ea_mod.SCALARS: 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, {}).update({e.step: e.value for e in acc.Scalars(tag)})
    return out

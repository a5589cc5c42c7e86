"""Synthetic run directories in the exact on-disk format, for figure and experiment tests."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

SMALL_PONG = [
    "agent.start_learn=0",
    "model.N=40",
    "agent.N=40",
    "phases.T=60",
    "phases.T_startup=5",
    "phases.T_dream=12",
    "phases.T_warmup=4",
]
"""A small Pong-from-RAM run (N = 40, 60-step games) for the phases' and variants' tests;
at T = 60 the opponent scores once in game 0, so r̂ is not 0 in the dreams (test_oracle)."""

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"


def load_script(path: Path) -> ModuleType:
    """A report script of docs/results (not a package) as a module, to call its main()."""
    spec = importlib.util.spec_from_file_location(f"script_{path.parent.name}_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


COLUMNS = (
    "realization seed game interactions reward model_xi_error model_r_error entropy "
    "agent_rate model_rate dream_return"
).split()


def write_metrics(path: Path, rewards: np.ndarray, offset: int = 0, steps: int = 100) -> None:
    """metrics.csv for rewards (R, G); realization indices start at ``offset``; every game
    has ``steps`` interactions."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r, row in enumerate(rewards):
            for g, rew in enumerate(row):
                w.writerow([offset + r, 0, g, (g + 1) * steps, rew, 1.0, 0.1, 1.0, 0.02, 0.03, ""])


def write_done(run_dir: Path, cfg, rewards: np.ndarray) -> None:
    """A finished run: config.json, metrics.csv, a checkpoint that covers its games (its
    metadata only: no weights in it), weights.safetensors and DONE."""
    import torch
    from safetensors.torch import save_file

    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(cfg.to_json())
    write_metrics(run_dir / "metrics.csv", rewards, cfg.realization_offset)
    (run_dir / "checkpoint").mkdir(exist_ok=True)
    none = {"none": torch.zeros(1)}
    save_file(
        none, str(run_dir / "checkpoint" / "state.safetensors"), {"games_done": str(cfg.games)}
    )
    save_file(none, str(run_dir / "weights.safetensors"))
    (run_dir / "DONE").write_text("")


def assert_same_run(a: Path, b: Path, what: str = "") -> None:
    """Two run directories hold the same run: ``metrics.csv`` byte for byte and the same
    tensors under the same names in ``weights.safetensors``."""
    import torch
    from safetensors.torch import load_file

    assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes(), what
    wa, wb = (load_file(str(d / "weights.safetensors")) for d in (a, b))
    assert set(wa) == set(wb), what
    assert all(torch.equal(wa[k], wb[k]) for k in wa), what


def stopped_and_resumed(cfg, out: Path, monkeypatch, at: int = 2) -> Path:
    """Train ``cfg`` into ``out``, stopped by an error as game ``at`` starts (after the
    checkpoint before it), then resumed from that checkpoint: the run's directory."""
    from biodream.run import training

    real = training.play_game

    def stop(sys, hooks, game, run=None):
        if game == at:
            raise RuntimeError("stopped")
        return real(sys, hooks, game, run)

    monkeypatch.setattr(training, "play_game", stop)
    with pytest.raises(RuntimeError, match="stopped"):
        training.train(cfg, out, progress=False)
    monkeypatch.setattr(training, "play_game", real)
    return Path(training.train(cfg, out, progress=False, resume=True))


def run(tmp_path: Path, name: str, sets=(), games=2, B=2, offset=0, record=(0, 1)):
    """Train SMALL_PONG + ``sets`` in float64 into ``tmp_path/name``, recording ``record``:
    (run dir, {record stem: {key: array}})."""
    from biodream.core.config import resolve
    from biodream.run.training import train

    cfg = resolve(
        "authors",
        SMALL_PONG + list(sets),
        world="pong-ram",
        realizations=B,
        realization_offset=offset,
        games=games,
        dtype="float64",
        record=list(record),
    )
    d = Path(train(cfg, tmp_path / name, progress=False))
    recs = {}
    for f in sorted((d / "records").glob("*.npz")):
        with np.load(f) as z:
            recs[f.stem] = {k: z[k] for k in z.files}
    return d, recs


def same(a: dict, b: dict, keys) -> None:
    """The records ``a`` and ``b`` are equal at ``keys``."""
    for k in keys:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def not_end(rec: dict) -> list[str]:
    """A record's keys but the end-of-episode entries."""
    return [k for k in rec if not k.endswith(".end")]


ORACLE_PONG = [
    "agent.start_learn=0",
    "model.N=60",
    "agent.N=50",
    "phases.T=60",
    "phases.T_startup=5",
    "phases.T_dream=12",
    "phases.T_warmup=4",
    "agent.update_every_episode=false",
    "model.zero_diag=true",
    "phases.reset_noops=0",
]
"""Small networks and episodes, large enough that both modules spike, and long enough (T = 60
agent steps) that the opponent scores once in Pong (about agent step 58): with T = 30 every
reward is 0, so the agent's evidence G, the model's R^r and the dream's r̂ all stay 0 and the
policy-gradient part of the comparison would be vacuous.

The switches are tested with the bookkeeping of SPEC §6 (an update only where an episode has
evidence, W^M without self-connections, ξ_0 read at the reset), which isolates each switch;
SPEC §6b's bookkeeping, which the `authors` preset follows, has its own tests below
(:data:`SPEC_6B`). With ξ_0 read one NOOP later, realization 1 gets no reward in game 0."""

"""``biodream bench``: where the time of a game goes, measured, never asserted.

Prints, for a world (Pong from RAM by default): the time per realization-game for several
batch sizes B with and without dreaming and with planning; the split of an awake game into
emulator, network dynamics, world-model learning and agent learning (each timed alone with
the real classes); the ratio of the model's learning step to the memory-bandwidth floor of
the bytes it must touch. The speed-up over the numpy oracle (a test reference, not part
of the package) is ``benchmarks/oracle_speed.py``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from biodream.core.config import resolve
from biodream.run.training import build_run, play_game
from biodream.worlds.base import step_all

CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
"""Cores this process may use (the estimate assumes one training process per core)."""


def _clock(fn, repeat: int) -> float:
    """Best-of-3 mean seconds per call of ``fn`` over ``repeat`` calls."""
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t) / repeat)
    return best


def memory_bandwidth(mb: int = 256) -> float:
    """Bytes per second of a large copy (read + write) on this thread."""
    a = torch.empty(mb * 2**20 // 4, dtype=torch.float32)
    b = torch.empty_like(a)
    b.copy_(a)
    s = _clock(lambda: b.copy_(a), 3)
    return 2 * a.numel() * 4 / s


def time_per_game(
    world: str, B: int, overrides: list[str], games: int, device: str, dtype: str
) -> float:
    """Seconds per realization-game of the full loop (awake + dreams), agent learning on."""
    cfg = resolve(
        "authors",
        ["agent.start_learn=0", *overrides],
        world=world,
        realizations=B,
        games=games + 1,
        device=device,
        dtype=dtype,
    )
    system, hooks = build_run(cfg)
    play_game(system, hooks, 0)  # warm-up
    t = time.perf_counter()
    for g in range(1, games + 1):
        play_game(system, hooks, g)
    _sync(device)
    return (time.perf_counter() - t) / games / B


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def split(
    world: str, B: int, device: str, dtype: str, N: int | None = None, extra: Sequence[str] = ()
) -> dict[str, float]:
    """Seconds per realization-game of each part of an awake game, timed alone."""
    sets = ["agent.start_learn=0"] + ([f"agent.N={N}", f"model.N={N}"] if N else []) + [*extra]
    cfg = resolve("authors", sets, world=world, realizations=B, device=device, dtype=dtype)
    system, hooks = build_run(cfg)
    T = cfg.phases.T_startup + cfg.phases.T
    K = system.spec.n_actions
    rng = np.random.default_rng(0)

    def emulator():
        for w in system.worlds:
            w.reset()
        for _ in range(T):
            step_all(system.worlds, rng.integers(K, size=len(system.worlds)).tolist())

    xi = system.tensor(np.stack([w.reset() for w in system.worlds]))
    xi_in = system.xi_in(xi)
    u = torch.rand(T, B, dtype=system.dtype, device=system.device)

    def dynamics():
        # the model does not learn here, so its W ŝ takes the path of dreams and plans; in
        # an awake game its learning pass gives W ŝ (counted under model learning)
        system.agent.reset()
        system.model.reset()
        for t in range(T):
            a, _ = system.agent.act(xi_in, u[t])
            system.model.predict(a, xi_in)
        _sync(device)

    eps_xi = torch.randn(B, system.spec.dim, dtype=system.dtype, device=system.device) * 1e-3
    eps_r = torch.zeros(B, dtype=system.dtype, device=system.device)

    dynamics()  # leave both modules in a state of a running game (non-zero traces)

    def model_learning():
        for _ in range(T):
            system.model.learn(eps_xi, eps_r)
        _sync(device)

    def agent_learning():
        ev = system.evidence(cfg.phases.T, hooks.value_fn)
        pi = system.agent.pi
        a = torch.zeros(B, dtype=torch.long, device=system.device)
        r = torch.zeros(B, dtype=system.dtype, device=system.device)
        for _ in range(cfg.phases.T):
            system.agent.accumulate(ev, a, pi, r)
        system.agent.update(*ev.total())
        _sync(device)

    parts = {
        "emulator": emulator,
        "network dynamics": dynamics,
        "model learning": model_learning,
        "agent learning": agent_learning,
    }
    if device != "cpu":
        parts.pop("emulator")
    out = {}
    for name, fn in parts.items():
        fn()
        out[name] = _clock(fn, 1) / B
    out["_T"] = T
    out["_N"] = cfg.model.N
    out["_itemsize"] = torch.empty(0, dtype=system.dtype).element_size()
    out["_passes"] = 6 if system.model.fused is not None else 9
    return out


def _game_times(say, world: str, batches, games: int, device: str, dtype: str) -> dict:
    """Seconds per realization-game, awake / 1 dream / planning, for each batch size B."""
    say("time per realization-game (N = 500, T = 100 + 20 start-up, agent learning on):")
    say(f"{'B':>5} {'awake only':>12} {'1 dream':>12} {'plan n_fut=1':>14}")
    per = {}
    for B in batches:
        row = []
        for name, sets in (
            ("awake", ["phases.n_dreams=0"]),
            ("dream", ["phases.n_dreams=1"]),
            ("plan", ["phases.n_dreams=0", "phases.n_fut=1"]),
        ):
            s = time_per_game(world, B, sets, games, device, dtype)
            per[(B, name)] = s
            row.append(s)
        say(f"{B:>5} {row[0] * 1e3:>10.1f}ms {row[1] * 1e3:>10.1f}ms {row[2] * 1e3:>12.1f}ms")
    return per


def _awake_split(say, world: str, Bmax: int, device: str, dtype: str) -> None:
    """One awake game split by part, the other W ŝ kernel, the learning step's bandwidth floor."""
    sp = split(world, Bmax, device, dtype)
    bw = memory_bandwidth() if device == "cpu" else None
    say(f"split of one awake game, B = {Bmax}, per realization-game:")
    for k, v in sp.items():
        if not k.startswith("_"):
            say(f"  {k:18s} {v * 1e3:8.2f} ms")
    other = "dense" if device == "cpu" else "sparse"
    sets = [f"agent.kernel={other}", f"model.rec_kernel={other}"]
    alt = split(world, Bmax, device, dtype, extra=sets)["network dynamics"]
    say(
        f"  network dynamics with {' '.join(sets)} (W ŝ as "
        f"{'one product' if other == 'dense' else 'a gather of spiking columns'}): "
        f"{alt * 1e3:.2f} ms"
    )
    # bytes per weight the step must move: torch.optim.Adam path: grad written, then W, grad,
    # m, v read and W, m, v written, W read again for W ŝ (9); fused pass: W, m, v read and
    # written once (6)
    nbytes = sp["_passes"] * sp["_N"] ** 2 * sp["_itemsize"]
    per_step = sp["model learning"] / sp["_T"]
    if bw:
        floor = nbytes / bw
        say(
            f"  model learning step: {per_step * 1e6:.0f} µs per realization vs the bandwidth "
            f"floor {floor * 1e6:.0f} µs ({nbytes / 1e6:.1f} MB at {bw / 1e9:.1f} GB/s): "
            f"ratio {per_step / floor:.2f}"
        )


def _large(say, world: str, N: int, device: str, dtype: str, first: bool) -> None:
    """The awake game split of one large network (B = 1)."""
    if first:
        say("")
        say("large networks (awake game split, B = 1):")
    parts = split(world, 1, device, dtype, N=N)
    tot = sum(v for k, v in parts.items() if not k.startswith("_"))
    say(
        f"  N = {N}: "
        + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in parts.items() if not k.startswith("_"))
        + f"; total {tot:.2f} s"
    )


def run_bench(
    world: str = "pong-ram",
    batches=(1, 10),
    games: int = 3,
    device: str = "cpu",
    dtype: str = "float32",
    large=(2000, 4000),
    threads: int = 1,
) -> str:
    """Measure and return the report as text (also printed by the CLI as it goes)."""
    torch.set_num_threads(threads)
    lines = [
        f"biodream bench: world {world}, device {device}, {dtype}, torch "
        f"{torch.__version__}, {threads} thread(s), {platform.processor() or platform.machine()}"
    ]

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    say(lines[0])
    say("")
    per = _game_times(say, world, batches, games, device, dtype)
    Bmax = max(batches)
    t_dream = per[(Bmax, "dream")]
    say(
        f"  a condition of 30 realizations x 2000 games, 1 dream per game, on {CORES} cores "
        f"(B = {Bmax} rate, one process per core): about {30 * 2000 * t_dream / CORES / 60:.0f} min"
    )
    say("")
    _awake_split(say, world, Bmax, device, dtype)
    for N in large or ():
        _large(say, world, N, device, dtype, first=N == large[0])
    return "\n".join(lines)


def live_trend(run_dir: Path) -> list[tuple[int, int, float]]:
    """(first game, games, seconds per game) of each stretch between checkpoints of a run,
    from its ``timing.json`` (empty for runs made before it held ``blocks``, or without
    the file). A ``timing.json`` that is not what training writes (not JSON, not an
    object, a block that is not ``[first game, games, seconds, ...]`` of numbers, a
    non-finite or negative time) is a one-line :class:`RunError`: never shown as an older
    run's missing times, never a traceback."""
    from biodream.run.safe_io import RunError, read_bytes

    path = Path(run_dir) / "timing.json"
    if not os.path.lexists(path):
        return []
    try:
        data = json.loads(read_bytes(path).decode("utf-8"))  # not UTF-8: damaged as well
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        blocks = data.get("blocks", [])
        if not isinstance(blocks, list):
            raise ValueError("'blocks' is not a list")
        out = []
        for i, b in enumerate(blocks):
            if not isinstance(b, list) or len(b) < 3:
                raise ValueError(f"block {i} is not [first game, games, seconds, ...]")
            first, n, sec = int(b[0]), int(b[1]), float(b[2])
            if first < 0 or n < 0 or not math.isfinite(sec) or sec < 0:
                raise ValueError(f"block {i} holds {b[:3]!r}")
            if n > 0:
                out.append((first, n, sec / n))
    except (ValueError, TypeError, OverflowError) as err:
        raise RunError(f"{path}: damaged ({err}); the run itself is untouched") from None
    return out


def trend(run_dir: Path, games: int = 6, early: int = 100) -> dict[str, float]:
    """Seconds per batch-game of the run's config from two states, in this process:
    ``early``, fresh weights playing game ``early`` on (agent learning on, past
    ``start_learn``), and ``late``, the state of the run's checkpoint. The two alternate
    game by game (ABAB...), so that a change in the host's speed hits both alike; medians."""
    from biodream.run.directory import RunDir, RunError, read_config
    from biodream.run.training import load_checkpoint

    run_dir = Path(run_dir)
    cfg = read_config(run_dir)
    late, late_hooks = build_run(cfg)
    g_late = load_checkpoint(RunDir(run_dir, cfg), late, late_hooks)
    if g_late == 0:
        raise RunError(f"{run_dir}: no checkpoint to time (train it for a while first)")
    fresh, fresh_hooks = build_run(cfg)
    g_early = max(early, cfg.agent.start_learn)
    times: dict[str, list[float]] = {"early": [], "late": []}
    for i in range(games + 1):
        for name, system, hooks, g in (
            ("early", fresh, fresh_hooks, g_early),
            ("late", late, late_hooks, g_late),
        ):
            t = time.perf_counter()
            play_game(system, hooks, g + i)
            if i:  # the first game of each warms up (compiles)
                times[name].append(time.perf_counter() - t)
    return {
        "early_game": g_early,
        "late_game": g_late,
        "early": float(np.median(times["early"])),
        "late": float(np.median(times["late"])),
    }


def format_trend(run_dir: Path, games: int = 6) -> str:
    """The text ``biodream bench --trend RUN_DIR`` prints."""
    lines = [f"time per game over the run {run_dir}:"]
    blocks = live_trend(run_dir)
    if blocks:
        lines.append("  as it ran (timing.json, seconds per batch-game between checkpoints):")
        lines.append("    " + "  ".join(f"{g}-{g + n - 1}: {s:.3f}" for g, n, s in blocks))
    else:
        lines.append("  as it ran: no per-checkpoint times in timing.json (an older run)")
    t = trend(run_dir, games)
    ratio = t["late"] / t["early"]
    lines.append(
        f"  measured now, alternating in one process: game {t['early_game']} from fresh weights "
        f"{t['early']:.3f} s, game {t['late_game']} from the checkpoint {t['late']:.3f} s "
        f"(ratio {ratio:.2f})"
    )
    return "\n".join(lines)

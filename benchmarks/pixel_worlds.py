"""A Boxing-from-pixels game against a Pong-from-pixels game, alternated in one process,
and the floor of their ratio part by part (issue 30: a Boxing game at most 2x Pong's)::

    python benchmarks/pixel_worlds.py --rounds 2 --B 10 --games 2

Per round and world: seconds per realization-game of an awake game (agent learning on, no
dream) with its steps, and the milliseconds per realization-step of the B
worlds stepped together (``step_all``: the emulator's frames and, for Boxing, the default
conv encoder on the B frames in one call). The networks' share of a step is Pong's game time
per step less its world step; the floor is the ratio a Boxing game would have if nothing
but its world step differed: (Boxing's world step + that share) x Boxing's steps per game
/ Pong's game time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from biodream.core.config import resolve
from biodream.run.training import build_run, play_game
from biodream.worlds import make_world
from biodream.worlds.base import step_all

WORLDS = ("boxing-pixels", "pong-pixels")


def game_time(world: str, B: int, games: int, options: dict) -> tuple[float, float]:
    """Seconds per realization-game of awake games (agent learning on, no dream) and their
    mean steps per game (start-up included), after one warm-up game."""
    sets = [f"world_options.{k}={v}" for k, v in options.items()]
    cfg = resolve("authors", ["agent.start_learn=0", "phases.n_dreams=0", *sets], world=world,
                  realizations=B, games=games + 1)  # fmt: skip
    system, hooks = build_run(cfg)
    play_game(system, hooks, 0)
    steps = 0.0
    t = time.perf_counter()
    for g in range(1, games + 1):
        res, _ = play_game(system, hooks, g)
        steps += float(np.mean(res.steps)) + cfg.phases.T_startup
    return (time.perf_counter() - t) / games / B, steps / games


def world_step_ms(world: str, B: int, steps: int, options: dict) -> float:
    """Milliseconds per realization-step of B worlds stepped together on random actions."""
    worlds = [make_world(world, b, **options) for b in range(B)]
    for w in worlds:
        w.reset()
    rng, K = np.random.default_rng(0), worlds[0].spec.n_actions

    def step() -> None:
        for (_, _, done), w in zip(step_all(worlds, rng.integers(K, size=B).tolist()), worlds,
                                   strict=True):  # fmt: skip
            if done:
                w.reset()

    for _ in range(10):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t) / steps / B * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--B", type=int, default=10)
    ap.add_argument("--games", type=int, default=2)
    ap.add_argument("--steps", type=int, default=100, help="world steps timed per world")
    ap.add_argument("--encoder", default=None, help="Boxing's encoder folder (default: its own)")
    ap.add_argument("--encoder-arch", default=None, help="with --encoder: paper or conv")
    a = ap.parse_args()
    boxing = {"encoder": a.encoder} if a.encoder else {}
    if a.encoder_arch:
        boxing["encoder_arch"] = a.encoder_arch
    torch.set_num_threads(1)
    for r in range(a.rounds):
        game, n, step = {}, {}, {}
        for w in WORLDS:
            options = boxing if w == "boxing-pixels" else {}
            game[w], n[w] = game_time(w, a.B, a.games, options)
            step[w] = world_step_ms(w, a.B, a.steps, options)
            print(f"round {r}: {w}: {game[w] * 1e3:.1f} ms per realization-game of "
                  f"{n[w]:.0f} steps, world step {step[w]:.3f} ms per realization-step",
                  flush=True)  # fmt: skip
        box, pong = "boxing-pixels", "pong-pixels"
        net = game[pong] * 1e3 / n[pong] - step[pong]  # the networks' ms per step
        floor = (step[box] + net) * n[box] / (game[pong] * 1e3)
        print(f"round {r}: Boxing / Pong game {game[box] / game[pong]:.2f}; networks' share "
              f"{net:.3f} ms per step; floor {floor:.2f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()

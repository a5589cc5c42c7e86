"""CPU seconds per realization-game of a branched-dreaming condition and of its controls,
late in a run, in one process, the conditions' games interleaved (so that the load of the
machine falls on all alike), and where a dreaming game's cost goes::

    python benchmarks/dream_cost.py --realizations 5 --games 100 --late 60

The conditions are ceiling-confirm's (Pong from RAM, ``--preset authors``), trained from
game 0; the agent learns from game 51 (``agent.start_learn``), and the window ``--late``
onwards is after that, where the rallies have lengthened:

- ``dreams``: "10 short dreams of 5" (the model learns awake; 10 branched dreams per game);
- ``(a) model, no dreams``: the same without its dreams (the model still learns awake);
- ``(b) 10 equal updates``: 10 extra updates from the game's own evidence, model frozen;
- ``(b0) frozen model``: no extra update, model frozen (the plain learner's cost).

So (dreams - a) is what the dreams themselves cost, (a - b0) the world model's awake
learning, and (b - b0) the 10 extra updates. Realization offset 200 as in ceiling-confirm.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from biodream.experiments.panels import condition_config
from biodream.experiments.registry import get_panel
from biodream.run.training import build_run, play_game
from biodream.variants import branch

DREAMS = "10 short dreams of 5"
EQUAL = "(b) 10 equal updates"
CONDITIONS: dict[str, tuple[str, list[str]]] = {
    "dreams": (DREAMS, []),
    "(a) model, no dreams": (DREAMS, ["phases.dream_branch=0"]),
    "(b) 10 equal updates": (EQUAL, []),
    "(b0) frozen model": (EQUAL, ["phases.replay_updates=0"]),
}
"""Name -> (ceiling-confirm's condition, overrides on it)."""


class Timed:
    """Wraps ``branch.branch_start`` (the replay of the real game up to each branch's start,
    the agent's steps with the weights the previous branch left) to sum its CPU seconds."""

    def __init__(self) -> None:
        self.inner, self.seconds, self.on = branch.branch_start, 0.0, False

    def __call__(self, *args, **kw):
        t = time.process_time()
        try:
            return self.inner(*args, **kw)
        finally:
            if self.on:
                self.seconds += time.process_time() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--realizations", "-B", type=int, default=5)
    ap.add_argument("--games", type=int, default=100)
    ap.add_argument("--late", type=int, default=60, help="first game of the late window")
    a = ap.parse_args()
    if not 0 <= a.late < a.games:
        ap.error("--late must be a game of the run (0 <= late < games)")
    torch.set_num_threads(1)
    panel = get_panel("ceiling-confirm")
    runs = {}
    for name, (label, extra) in CONDITIONS.items():
        cfg = condition_config(panel, label, realizations=a.realizations, games=a.games,
                               extra_overrides=extra)  # fmt: skip
        runs[name] = build_run(cfg)
    cpu = {name: np.zeros(a.games) for name in runs}
    replay = branch.branch_start = Timed()
    for g in range(a.games):
        for name, (system, hooks) in runs.items():
            replay.on = name == "dreams" and g >= a.late
            t = time.process_time()
            play_game(system, hooks, g)
            cpu[name][g] = time.process_time() - t
    replay.on = False
    B = a.realizations
    print(f"CPU s per realization-game, B = {B}, one thread, games {a.late}-{a.games - 1} "
          f"(early: 0-{a.late - 1})")  # fmt: skip
    late = {n: c[a.late :].sum() / (B * (a.games - a.late)) for n, c in cpu.items()}
    for name, c in cpu.items():
        early = c[: a.late].sum() / (B * a.late) if a.late else float("nan")
        print(f"  {name:22s} late {late[name]:.4f}   early {early:.4f}")
    ratio = late["dreams"] / late["(b) 10 equal updates"]
    print(f"dreams / (b) 10 equal updates, late: {ratio:.2f}")
    dreams = late["dreams"] - late["(a) model, no dreams"]
    model = late["(a) model, no dreams"] - late["(b0) frozen model"]
    extra = late["(b) 10 equal updates"] - late["(b0) frozen model"]
    print(
        f"a dreaming game, late: dreams {dreams:.4f} s ({dreams / late['dreams']:.0%}), "
        f"the model's awake learning {model:.4f} s ({model / late['dreams']:.0%}), "
        f"the rest {late['(b0) frozen model']:.4f} s; 10 equal updates cost {extra:.4f} s"
    )
    start = replay.seconds / (B * (a.games - a.late))
    print(
        f"of the dreams: the replay of the real game to each branch's start {start:.4f} s "
        f"({start / dreams:.0%}), the imagined steps and the updates {dreams - start:.4f} s"
    )
    floor = (late["dreams"] - dreams) / late["(b) 10 equal updates"]
    print(f"ratio if the dreams cost nothing: {floor:.2f}")


if __name__ == "__main__":
    main()

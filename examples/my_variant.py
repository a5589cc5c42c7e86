"""A dreaming variant of your own, in your own file: registered by name, run from Python
and from the command line, without editing biodream.

    python examples/my_variant.py                                   # 2 x 300 games, authors
    python examples/my_variant.py --preset debug --games 6 --out runs/mine-tiny
    biodream --plugin examples/my_variant.py train --set variants.real_baseline.decay=0.9 \\
        --set phases.n_dreams=1 --games 300 --out runs/mine

Shows: a :class:`biodream.Variant` that overrides two hooks and keeps a state of its own
(saved in checkpoints), :func:`biodream.register_variant` with its options' defaults, and
turning it on by name (``variants.real_baseline``). The variant: the agent's dreams credit
each imagined reward against a running baseline of the *real* game's reward per step,

    credit_t = r̂_t - b,   b ← decay b + (1 - decay) R_game / steps_game   (per realization),

so a dream only reinforces what it imagines doing better than the agent has been doing
in the real world. (The built-in ``phases.dream_baseline`` baselines the imagined reward
itself; this one anchors the dreams to reality.)
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import biodream


class RealRewardBaseline(biodream.Variant):
    """Dreams credit r̂ - b, b a running mean (rate 1 - ``decay``) of the real reward per step."""

    name = "real_baseline"

    def __init__(self, system, decay: float):
        self.decay = float(decay)
        self.b = torch.zeros(system.B, dtype=system.dtype, device=system.device)

    def after_game(self, system, hooks, ev, result, on: bool) -> None:
        """After each real game: b ← decay b + (1 - decay) × its reward per agent step."""
        per_step = result.reward / np.maximum(result.steps, 1)
        self.b.mul_(self.decay).add_(
            torch.as_tensor(per_step, dtype=self.b.dtype), alpha=1 - self.decay
        )

    def credit(self, r, r_ev, live):
        """An imagined step's credit: what the earlier variants made of r̂, less b (where live)."""
        return r_ev - self.b if live is None else torch.where(live, r_ev - self.b, r_ev)

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"real_baseline.b": self.b}

    def load_tensors(self, t: dict[str, torch.Tensor]) -> None:
        self.b.copy_(t["real_baseline.b"])


@biodream.register_variant("real_baseline", defaults={"decay": 0.9})
def make(system, options: dict) -> RealRewardBaseline:
    return RealRewardBaseline(system, options["decay"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="authors")
    ap.add_argument("--realizations", "-B", type=int, default=2)
    ap.add_argument("--games", type=int, default=300)
    ap.add_argument("--decay", type=float, default=0.9)
    ap.add_argument("--out", default="runs/my-variant")
    a = ap.parse_args()
    cfg = biodream.resolve(
        a.preset,
        ["phases.n_dreams=1", f"variants.real_baseline.decay={a.decay!r}"],
        realizations=a.realizations,
        games=a.games,
    )
    run = biodream.train(cfg, a.out)
    reward = run.metrics.reward
    last = max(1, min(50, reward.shape[1] // 2))
    first, late = reward[:, :last].mean(), reward[:, -last:].mean()
    print(
        f"{run.path}: {reward.shape[0]} realizations x {reward.shape[1]} games with variant "
        f"real_baseline (decay {a.decay}); mean reward, first {last} games {first:+.3f}, "
        f"last {last} {late:+.3f}"
    )


if __name__ == "__main__":
    main()

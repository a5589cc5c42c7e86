"""Milliseconds per world step (random actions, one thread) of the pixel worlds::

    python benchmarks/world_step.py --boxing-paper runs/encoders/boxing-paper \
        --boxing-conv runs/encoders/boxing-conv-elu-10
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from biodream.worlds import make_world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--boxing-paper", default=None, help="a paper encoder directory")
    ap.add_argument("--boxing-conv", default=None, help="a conv encoder directory")
    a = ap.parse_args()
    torch.set_num_threads(1)
    worlds: list[tuple[str, str, dict]] = [("pong-pixels", "pong-pixels", {})]
    for arch in ("paper", "conv"):
        enc = getattr(a, f"boxing_{arch}")
        if enc:
            kw = {"encoder": enc, "encoder_arch": arch}
            worlds.append((f"boxing ({arch})", "boxing-pixels", kw))
    for label, name, kw in worlds:
        w = make_world(name, 0, **kw)
        w.reset()
        rng, K = np.random.default_rng(0), w.spec.n_actions
        for _ in range(20):
            w.step(int(rng.integers(K)))
        t = time.perf_counter()
        for _ in range(a.steps):
            w.step(int(rng.integers(K)))
        print(f"{label}: {(time.perf_counter() - t) / a.steps * 1e3:.2f} ms per step", flush=True)


if __name__ == "__main__":
    main()

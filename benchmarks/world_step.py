"""Milliseconds per world step (random actions, one thread) of the pixel worlds::

    python benchmarks/world_step.py --boxing-paper runs/encoders/boxing-paper \
        --boxing-conv runs/encoders/boxing-conv-elu-10

and, with ``--boxing-conv``, where a Boxing step goes: the emulator's 4 frames (Pong's for
comparison), the gray screen, the conv encoder layer by layer, and one encoder call per
frame against one call for a batch of B frames (``--batch``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from biodream.worlds import make_world
from biodream.worlds.atari import act_frames, make_ale
from biodream.worlds.encoders import AutoencoderEncoder, load_encoder


def _ms(fn, n: int) -> float:
    for _ in range(5):
        fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n * 1e3


def boxing_split(encoder: str, steps: int, batch: int) -> None:
    """The parts of one Boxing step and the batched encoder."""
    for game in ("pong", "boxing"):
        ale = make_ale(game, 0, 0.25).ale
        acts = ale.getMinimalActionSet()

        def step(ale=ale, acts=acts):
            act_frames(ale, acts[0], 4)
            if ale.game_over():
                ale.reset_game()

        print(f"  {game} emulator, 4 frames: {_ms(step, steps):.3f} ms", flush=True)
    gray = np.empty((210, 160), np.uint8)

    def screen() -> None:
        ale.getScreenGrayscale(gray)
        gray.ravel() / 255.0

    print(f"  gray screen / 255: {_ms(screen, steps):.3f} ms")
    model, _ = load_encoder(encoder)
    enc = AutoencoderEncoder(model)
    x = np.random.default_rng(0).random((batch, model.n_in))
    with torch.inference_mode():
        h = (torch.as_tensor(x[:1], dtype=torch.float32) - model.input_mean) / model.input_scale
        for layer in model.encoder:
            out = layer(h)
            ms = _ms(lambda layer=layer, h=h: layer(h), steps)
            print(f"    {type(layer).__name__:10s} -> {tuple(out.shape)}: {ms:.3f} ms")
            h = out
    one = _ms(lambda: [enc.encode(x[b]) for b in range(batch)], max(steps // batch, 10)) / batch
    many = _ms(lambda: enc.encode(x), max(steps // batch, 10)) / batch
    diff = np.abs(np.stack([enc.encode(x[b]) for b in range(batch)]) - enc.encode(x)).max()
    print(
        f"  conv encoder per frame: one call per frame {one:.3f} ms, one call for {batch} "
        f"frames {many:.3f} ms (codes differ by up to {diff:.1e}: float32 summation order)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--boxing-paper", default=None, help="a paper encoder directory")
    ap.add_argument("--boxing-conv", default=None, help="a conv encoder directory")
    ap.add_argument("--batch", type=int, default=10, help="frames per batched encoder call")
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
    if a.boxing_conv:
        print("a Boxing step, taken apart:")
        boxing_split(a.boxing_conv, a.steps, a.batch)


if __name__ == "__main__":
    main()

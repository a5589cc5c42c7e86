"""Pilot: does an encoder that sees the frame averaged over 2 x 2 pixels (``pool=2``, 4x fewer
multiply-adds) lose reconstruction quality? The small diagnostic setup of README.md (2,000
random-policy training frames of env seed 0, 500 validation frames of seed 10000, 500 test
frames of seed 20000, 2 epochs, batch 64, Adam lr 1e-3, ELU, standardised), pool 1 and 2,
same weight seed. Prints the test ratio (MSE / mean frame's MSE) and the encoder's time per
frame (one thread, median of 5 rounds of 100 calls).

    python docs/results/boxing-encoder/pool_pilot.py > docs/results/boxing-encoder/pool-pilot.txt
"""

import statistics
import time

import torch

from biodream.worlds.encoder_training import (
    Fit,
    collect_frames,
    held_out_metrics,
    train_autoencoder,
)


def encode_ms(model, frame: torch.Tensor) -> float:
    rounds = []
    with torch.no_grad():
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(100):
                model.encode(frame)
            rounds.append((time.perf_counter() - t0) * 10)
    return statistics.median(rounds)


def main() -> None:
    torch.set_num_threads(1)
    train, val, test = (
        collect_frames("boxing", n, s) for n, s in ((2000, 0), (500, 10000), (500, 20000))
    )
    frame = torch.rand(1, 210 * 160)
    print("pool  test_ratio  val_mse_per_epoch  dead_units  train_s  encode_ms_per_frame")
    for pool in (1, 2):
        t0 = time.perf_counter()
        fit = Fit(epochs=2, batch_size=64, lr=1e-3, seed=0, patience=5)
        model, hist = train_autoencoder(train, val, "conv", fit, progress=False, pool=pool)
        s = time.perf_counter() - t0
        m = held_out_metrics(model, train, test)
        vals = ", ".join(f"{v:.5f}" for v in hist["val_mse"])
        print(
            f"{pool}     {m['ratio']:.3f}       {vals}   {m['n_dead']}           {s:.0f}      "
            f"{encode_ms(model, frame):.3f}"
        )


if __name__ == "__main__":
    main()

"""Does the default Boxing encoder (trained on random-policy frames only) also reconstruct the
states a trained agent reaches? Held-out metrics of the encoder on frames of the agent's own
real games (`biodream.watch.agent_frames`: nothing learns, env seeds from 20000, the test
seed of `encoder train`), beside its random-policy held-out frames (env seed 20000). The
mean frame of the ratio is that of the encoder's training frames (8,000 random-policy frames,
env seed 0, as it was trained).

    python docs/results/boxing-encoder/agent_frames_check.py RUN_DIR ... > agent-frames.txt
"""

import sys

import numpy as np

from biodream.watch import agent_frames
from biodream.worlds.atari import default_encoder_dir
from biodream.worlds.encoder_training import collect_frames, held_out_metrics
from biodream.worlds.encoders import load_encoder

N_TEST = 800
TEST_SEED = 20000


def line(label: str, m: dict) -> str:
    weakest = min(m["code_std_over_range"])
    return (
        f"{label:48s} {m['frames']:5d} frames  MSE {m['mse']:.6f}"
        f"  mean frame {m['mean_frame_mse']:.6f}  ratio {m['ratio']:.3f}"
        f"  dead units {m['n_dead']}  weakest unit's std/range {weakest:.3f}"
    )


def main(runs: list[str]) -> None:
    folder = default_encoder_dir()
    model, meta = load_encoder(folder)
    train = collect_frames("boxing", int(meta.get("frames", 8000)), int(meta.get("seed", 0)))
    print(f"encoder {folder} (trained on {len(train)} random-policy frames)")
    random_test = collect_frames("boxing", N_TEST, TEST_SEED)
    print(line("random policy, held-out games", held_out_metrics(model, train, random_test)))
    for run in runs:
        frames = agent_frames(run, N_TEST, TEST_SEED)
        print(line(f"agent of {run}", held_out_metrics(model, train, frames)))
        moved = np.abs(frames.astype(np.float32) - random_test[: len(frames)].mean(0)).mean()
        print(f"{'':48s} mean |agent frame - random mean frame| {moved / 255:.4f}")


if __name__ == "__main__":
    main(sys.argv[1:])

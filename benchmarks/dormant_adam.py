"""How much of the model's Adam state is exactly zero in a run's checkpoint: the room an
exact skip of dormant rows/columns of W would have (issue 13)::

    python benchmarks/dormant_adam.py RUN_DIR
"""

from __future__ import annotations

import sys

from safetensors.torch import load_file


def main() -> None:
    t = load_file(f"{sys.argv[1]}/checkpoint/state.safetensors")
    m, v = t["model.W.adam.exp_avg"], t["model.W.adam.exp_avg_sq"]
    zero = (m == 0) & (v == 0)
    cols = zero.all(1).float().mean(1)  # presynaptic j: m = v = 0 for every i
    rows = zero.all(2).float().mean(1)
    print(f"columns with m = v = 0, per realization: {cols.numpy().round(3)}")
    print(f"rows with m = v = 0, per realization:    {rows.numpy().round(3)}")
    zm, zv = float((m == 0).float().mean()), float((v == 0).float().mean())
    print(f"entries with m = 0: {zm:.3f}, with v = 0: {zv:.3f}")


if __name__ == "__main__":
    main()

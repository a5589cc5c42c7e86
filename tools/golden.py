"""Byte-identity check for refactors (issue 28): tiny float64 runs of the phases and variants.

    python tools/golden.py --write tools/golden.json   # on the commit before a refactor
    python tools/golden.py --check tools/golden.json   # after it: exit 1 on any difference

Each case trains a few tiny games (Pong from RAM, and the pixel worlds' cheap paths where
they exist) and hashes ``metrics.csv`` and ``weights.safetensors``' tensors (not the file:
its metadata names the code's commit). A refactor that keeps the numbers keeps the hashes.

The hashes are those of one kind of CPU: torch picks its float64 kernels by the CPU's
vector instructions (``torch.backends.cpu.get_cpu_capability()``: AVX2, AVX512, ...), and
their sums round differently. The file records the capability it was written with; a check
on another refuses (exit 2): write the file again at the commit before the change, there.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

BASE = [
    "agent.start_learn=0",
    "model.N=40",
    "agent.N=40",
    "phases.T=60",
    "phases.T_startup=5",
    "phases.T_dream=12",
    "phases.T_warmup=4",
    "phases.T_branch=4",
]

CASES: dict[str, tuple[str, list[str]]] = {
    "no-dreaming": ("authors", ["phases.n_dreams=0"]),
    "dreaming": ("authors", []),
    "paper-dream": ("paper", ["phases.n_dreams=1"]),
    "planning": ("authors", ["phases.n_dreams=0", "phases.n_fut=3"]),
    "no-awake-pg": ("authors", ["agent.learn_awake=false", "model.freeze_after=60"]),
    "baseline": ("authors", ["phases.dream_baseline=0.9", "phases.dream_baseline_scale=true"]),
    "gate": ("authors", ["phases.dream_gate=true"]),
    # no "stop" case: in runs this small no dreamed ball leaves play after being in it, so
    # phases.dream_stop_out_of_play changes nothing here (checked: identical hashes with and
    # without it); its rule is tested in tests/variants/test_dream_variants.py
    "branch": ("authors", ["phases.dream_branch=2", "phases.n_dreams=0"]),
    "replay": ("authors", ["phases.n_dreams=0", "phases.replay_updates=2"]),
    "dream-adam": ("authors", ["agent.dream_adam=true"]),
    "critic": ("authors", ["agent.critic=true", "agent_fast=true"]),
    "population": ("authors", ["inputs.code=population", "inputs.units=5"]),
    "ceiling": (
        "authors",
        [
            "phases.dream_branch=2",
            "phases.n_dreams=0",
            "phases.branch_dynamics=emulator",
            "phases.branch_reward=emulator",
        ],
    ),  # fmt: skip
    "ceiling-half": (
        "authors",
        ["phases.dream_branch=2", "phases.n_dreams=0", "phases.branch_reward=emulator"],
    ),
    "dynapse": ("dynapse", ["agent.N=40", "model.N=40", "phases.T=60", "agent.start_learn=0"]),
    "pixels": ("authors", ["phases.n_fut=2"]),
}
WORLDS = {"pixels": "pong-pixels"}
"""The world of a case, where it is not Pong from RAM."""


def _digest_run(d: Path) -> dict[str, str]:
    from biodream.run.training import load_weights

    w = load_weights(d / "weights.safetensors")
    h = hashlib.sha256()
    for k in sorted(w):
        h.update(k.encode())
        h.update(w[k].contiguous().numpy().tobytes())
    return {
        "metrics": hashlib.sha256((d / "metrics.csv").read_bytes()).hexdigest(),
        "weights": h.hexdigest(),
    }


CAPABILITY = "cpu_capability"
"""The key of golden.json that says on which kind of CPU its hashes were made."""


def cpu_capability() -> str:
    import torch

    return str(torch.backends.cpu.get_cpu_capability())


def run_cases(names: list[str]) -> dict[str, dict[str, str]]:
    from biodream.core.config import resolve
    from biodream.run.training import train

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            preset, sets = CASES[name]
            base = BASE if preset != "dynapse" else []
            cfg = resolve(
                preset,
                base + sets,
                world=WORLDS.get(name, "pong-ram"),
                realizations=2,
                games=3,
                dtype="float64",
            )
            d = Path(train(cfg, Path(tmp) / name, progress=False))
            out[name] = _digest_run(d)
            print(f"{name:14s} {out[name]['metrics'][:12]} {out[name]['weights'][:12]}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    p.add_argument("--only", nargs="*", default=None, help="a subset of the cases")
    a = p.parse_args(argv)
    names = a.only or list(CASES)
    here = cpu_capability()
    if a.check:
        want = json.loads(a.check.read_text())
        written = want.pop(CAPABILITY, None)
        if written != here:
            print(
                f"{a.check} was written on a CPU of capability {written}, this one is {here}: "
                "write it again at the commit before the change (--write) and check that"
            )
            return 2
    got = run_cases(names)
    if a.write:
        record = {CAPABILITY: here, **got}
        a.write.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        return 0
    bad = [n for n in names if want.get(n) != got[n]]
    for n in bad:
        print(f"DIFFERENT: {n}")
    print("identical" if not bad else f"{len(bad)} of {len(names)} cases differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

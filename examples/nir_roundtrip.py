"""Export a trained run to NIR, read it back, and run it: biodream's own rebuild and
snnTorch's importer, against the spikes the run recorded.

    biodream train --world pong-ram -B 1 --games 300 --record 299 --out runs/nir
    python examples/nir_roundtrip.py runs/nir --game 299

Shows: ``biodream export --format nir`` writes the agent and the world model as NIR graphs
(``nir.read`` reads them back with every weight); the graph's weights and metadata drive
biodream's LIF step to the recorded game's spikes (≥ 99 % identical entries); snnTorch's
``import_from_nir`` cannot read the faithful graph (no ``LI`` node) and runs the lossy
profile far from the recorded spikes (docs/interop.md, "NIR: what blocks an external
simulator"). The export and the comparison take seconds; the training above is under a
minute of one core (about 0.08 s per game, docs/performance.md).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

import nir
import numpy as np

from biodream.core.config import load_config
from biodream.interop.nir_export import (
    biodream_spikes,
    export_nir,
    snntorch_spikes,
    spike_agreement,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", help="a run trained with --record GAME")
    ap.add_argument("--game", type=int, required=True, help="a recorded game (--record)")
    ap.add_argument("--realization", type=int, default=0)
    a = ap.parse_args()
    run = Path(a.run_dir)
    rec_path = run / "records" / f"game_{a.game}.npz"
    if not rec_path.exists():
        raise SystemExit(f"error: {rec_path}: no such record (train with --record {a.game})")

    out = Path(tempfile.mkdtemp(prefix="nir-"))
    paths = export_nir(run, a.realization, out)
    graph = nir.read(str(paths[0]))  # agent.nir
    print(f"exported {', '.join(p.name for p in paths)} to {out}; nodes of agent.nir: "
          f"{', '.join(sorted(graph.nodes))}")  # fmt: skip

    cfg = load_config(str(run / "config.json"))
    rec = np.load(rec_path)
    b, t0 = a.realization - cfg.realization_offset, cfg.phases.T_startup
    s = rec["agent.s"][t0:, b]
    n = int(np.isfinite(s[:, 0]).sum())
    x = (rec["xi"][t0 : t0 + n, b] - rec["world.xi_offset"]) / rec["world.xi_scale"]
    if cfg.inputs.code != "scaled":
        raise SystemExit("error: this example drives the graph with ξ_in (inputs.code=scaled)")
    mine = biodream_spikes(graph, x)
    ag = spike_agreement(s[:n], mine)
    print(f"biodream's rebuild from the NIR graph vs the recorded game: "
          f"{ag['identical_fraction']:.4f} identical (t, i) entries, "
          f"{ag['coincident_fraction']:.3f} of the recorded spikes matched")  # fmt: skip

    from snntorch.import_nir import import_from_nir

    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import_from_nir(graph)
        print("snnTorch imported the faithful graph")
    except Exception as err:  # what snnTorch 1.0 raises: no mapping for LI
        print(f"snnTorch cannot import the faithful graph: {str(err).splitlines()[0][:100]}")
    theirs = snntorch_spikes(graph, x)
    ag = spike_agreement(s[:n], theirs)
    print(f"snnTorch's import of the lossy profile vs the recorded game: "
          f"{ag['identical_fraction']:.4f} identical entries, rates "
          f"{ag['rate_biodream']:.3f} (recorded) vs {ag['rate_other']:.3f} (snnTorch)")  # fmt: skip


if __name__ == "__main__":
    main()

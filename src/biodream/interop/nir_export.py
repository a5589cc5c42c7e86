"""``biodream export RUN_DIR --format nir``: each trained module as an NIR graph
(Neuromorphic Intermediate Representation, the ``nir`` package) for neuromorphic toolchains.

A module of SPEC §2-3 becomes the graph (node names in brackets)::

    [input] → [w_in] Affine(W_in, b = h) → [lif] LIF ⇄ recurrence:
              [lif] → [w_rec] Linear(W) → [syn] LI(τ_s) → [lif]
    [lif] → [ro_filter] LI(τ_ro) → [readout] Linear(R) → [output]

with NIR's continuous-time primitives τ dv/dt = (v_leak - v) + R I (LI, LIF) holding the
discrete update of SPEC §2, v ← d_m v + (1 - d_m)(W ŝ + I + h), ŝ ← d_s ŝ + (1 - d_s) s,
s̄ ← d_ro s̄ + (1 - d_ro) s, d = exp(-Δt/τ): LIF(τ_m, R = 1, v_leak = 0, v_th), the
constant input h as the bias of ``w_in``; LI(τ_s, R = 1) for ŝ, LI(τ_ro, R = 1) for s̄
(W ŝ = filter of W s: the filter and W commute). Times are in seconds.
Readouts: agent ``logits`` = c_y R^π s̄ (π = softmax, sampled: not a NIR node);
model ``dxi_hat`` = R^ξ s̄ and ``r_hat`` = R^r s̄, its input [c_a onehot(a), ξ_in].

What NIR cannot express is stated in the graph's metadata (and docs/interop.md): the
discrete step Δt and its exponential decays (an Euler step of Δt with τ reproduces d only
with τ_euler = Δt/(1 - d), also given); the reset by subtraction of w_res one step after a
spike (NIR's LIF resets to v_reset; ``v_reset`` = v_th - w_res is given as the nearest
form); the start state V_0; ŝ's update from the previous spikes (a one-step delay);
the input scaling ξ_in = (ξ - offset)/scale.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from biodream.interop import need

MODULES = ("agent", "model")


def _meta(c, world: dict, kind: str) -> dict:
    dt = c.dt * 1e-3
    d = {k: math.exp(-c.dt / getattr(c, f"tau_{k}")) for k in ("m", "s", "ro")}
    return {
        "source": "biodream",
        "module": kind,
        "time_unit": "s",
        "dt": dt,
        "discretization": (
            "discrete time, step dt; decays d = exp(-dt/tau): v <- d_m v + (1 - d_m)(W s_hat + "
            "W_in x + h) - w_res s_prev; s_hat <- d_s s_hat + (1 - d_s) s_prev (previous "
            "spikes); s = [v > v_th]; s_bar <- d_ro s_bar + (1 - d_ro) s"
        ),
        "decay": d,
        "tau_euler": {k: dt / (1 - v) for k, v in d.items()},
        "reset": "subtraction: v -= w_res on the step after a spike (not NIR's reset to "
        "v_reset; v_reset = v_th - w_res is its nearest form)",
        "w_res": c.w_res,
        "h": c.h,
        "V_0": c.V_0,
        "v_th": c.v_th,
        "initial_state": "v = V_0, s = s_hat = s_bar = 0 at every episode start",
        "stochastic": c.stochastic,
        "world": world,
        "not_expressible": [
            "discrete step dt with exponential decays",
            "reset by subtraction of w_res (with one step delay)",
            "initial membrane potential V_0",
            "softmax policy and sampling (agent)" if kind == "agent" else "learning rules",
            "learning rules (weights are frozen in the export)",
        ],
    }


def module_graph(kind: str, c, W, W_in, readouts: dict, input_name: str, world: dict):
    """One module as an NIR graph; ``readouts`` maps an output name to its (n, N) matrix."""
    nir = need("nir", "nir")
    N, n_in = W_in.shape
    ones = np.ones(N, np.float32)
    f = np.float32
    ms = 1e-3
    nodes = {
        "input": nir.Input({"input": np.array([n_in])}),
        "w_in": nir.Affine(weight=W_in.astype(f), bias=(c.h * ones).astype(f)),
        "lif": nir.LIF(
            tau=c.tau_m * ms * ones,
            r=ones.copy(),
            v_leak=0 * ones,
            v_threshold=c.v_th * ones,
            v_reset=(c.v_th - c.w_res) * ones,
        ),
        "w_rec": nir.Linear(weight=W.astype(f)),
        "syn": nir.LI(tau=c.tau_s * ms * ones, r=ones.copy(), v_leak=0 * ones),
        "ro_filter": nir.LI(tau=c.tau_ro * ms * ones, r=ones.copy(), v_leak=0 * ones),
    }
    edges = [
        ("input", "w_in"),
        ("w_in", "lif"),
        ("lif", "w_rec"),
        ("w_rec", "syn"),
        ("syn", "lif"),
        ("lif", "ro_filter"),
    ]
    for name, R in readouts.items():
        nodes[f"readout_{name}"] = nir.Linear(weight=R.astype(f))
        nodes[f"output_{name}"] = nir.Output({"output": np.array([R.shape[0]])})
        edges += [("ro_filter", f"readout_{name}"), (f"readout_{name}", f"output_{name}")]
    meta = _meta(c, world, kind)
    meta["input"] = input_name
    # NIR keeps metadata values simple: nested parts as JSON text
    flat = {k: (json.dumps(v) if isinstance(v, (dict, list)) else v) for k, v in meta.items()}
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata=flat)


def export_graphs(run_dir: Path | str, realization: int = 0) -> dict:
    """{module: NIR graph} of one realization of a trained run."""
    from biodream.run.trained_networks import trained_realization

    cfg, b, weights, spec = trained_realization(run_dir, realization)
    t = {k: v[b].double().numpy() for k, v in weights.items()}
    world = {
        "name": cfg.world,
        "xi_names": list(spec.xi_names),
        "xi_offset": np.asarray(spec.xi_offset, float).tolist(),
        "xi_scale": np.asarray(spec.xi_scale, float).tolist(),
        "actions": spec.n_actions,
        "realization": realization,
        "input_code": cfg.inputs.model_dump(),  # biodream.core.inputs: what W_in reads
    }
    a, m = cfg.agent, cfg.model
    return {
        "agent": module_graph(
            "agent",
            a,
            t["agent.W"],
            t["agent.W_in"],
            {"logits": a.c_y * t["agent.R_pi"]},
            "xi_in = (xi - xi_offset) / xi_scale",
            world,
        ),
        "model": module_graph(
            "model",
            m,
            t["model.W"],
            t["model.W_in"],
            {"dxi_hat": t["model.R_xi"], "r_hat": t["model.R_r"]},
            f"[c_a onehot(action), xi_in], c_a = {m.c_a}: action columns first",
            world,
        ),
    }


def export_nir(
    run_dir: Path | str, realization: int = 0, out: Path | str | None = None
) -> list[Path]:
    """Write ``<out>/agent.nir`` and ``<out>/model.nir`` (default out: RUN_DIR/nir)."""
    nir = need("nir", "nir")
    graphs = export_graphs(run_dir, realization)
    from biodream.run.safe_io import ensure_dir, write_with

    root = Path(out) if out else Path(run_dir)
    out = ensure_dir(Path(out) if out else Path(run_dir) / "nir", root)
    paths = []
    for name, g in graphs.items():

        def _write(p: str, g=g) -> None:
            nir.write(p, g)

        paths.append(write_with(out / f"{name}.nir", _write))
    return paths


# ----------------------------------------------------------------------------- snnTorch

SNNTORCH_DT = 1e-4
"""The step snnTorch's NIR importer assumes (β = 1 - dt/τ, in its ``import_nir``)."""


def snntorch_profile(graph):
    """The exported agent/model graph rewritten into what snnTorch's importer reads, a
    *lossy* form of SPEC §2 (used to measure how much of the dynamics survives):

    snnTorch's RLeaky is mem_t = β mem_{t-1} + I_t + V s_{t-1}, reset to zero after a spike,
    with β = 1 - 1e-4/τ, and its importer maps only Affine/Linear/LIF (no LI) and a
    recurrence LIF ⇄ Linear. So: LIF τ = 1e-4/(1 - d_m) (β = d_m), R = τ/1e-4; input
    Affine × (1 - d_m); the recurrence ŝ → its newest term, Linear (1 - d_m)(1 - d_s) W;
    the readout filter and the reset by subtraction of w_res are dropped (reset to zero in
    the step of the spike); V_0 becomes 0.
    Output: the spikes of ``lif``."""
    nir = need("nir", "nir")
    meta = graph.metadata
    dec = json.loads(meta["decay"]) if isinstance(meta["decay"], str) else meta["decay"]
    dm, ds = dec["m"], dec["s"]
    w_in, lif, w_rec = graph.nodes["w_in"], graph.nodes["lif"], graph.nodes["w_rec"]
    N = w_rec.weight.shape[0]
    tau = np.full(N, SNNTORCH_DT / (1 - dm))
    nodes = {
        "input": nir.Input(graph.nodes["input"].input_type),
        "w_in": nir.Affine(weight=(1 - dm) * w_in.weight, bias=(1 - dm) * w_in.bias),
        "lif": nir.LIF(
            tau=tau,
            r=tau / SNNTORCH_DT,
            v_leak=np.zeros(N),
            v_threshold=np.asarray(lif.v_threshold),
            v_reset=np.zeros(N),
        ),
        "w_rec": nir.Linear(weight=(1 - dm) * (1 - ds) * w_rec.weight),
        "output": nir.Output({"output": np.array([N])}),
    }
    edges = [("input", "w_in"), ("w_in", "lif"), ("lif", "w_rec"), ("w_rec", "lif")]
    edges.append(("lif", "output"))
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata={"profile": "snntorch (lossy)"})


def biodream_spikes(graph, x: np.ndarray) -> np.ndarray:
    """Spikes (T, N) of biodream's own dynamics (:func:`biodream.core.neurons.lif_step`, float64)
    driven by inputs x (T, n_in), with the parameters and weights read from the graph."""
    import torch

    from biodream.core.neurons import LIFParameters, lif_init, lif_step

    meta = graph.metadata
    dec = json.loads(meta["decay"]) if isinstance(meta["decay"], str) else meta["decay"]
    p = LIFParameters(
        d_m=dec["m"],
        d_s=dec["s"],
        d_ro=dec["ro"],
        v_th=float(meta["v_th"]),
        V_0=float(meta["V_0"]),
        h=0.0,
        w_res=float(meta["w_res"]),
        stochastic=False,
        dv=1.0,
        dv_p=1.0,
    )  # fmt: skip  (h is the bias of w_in)
    W = torch.as_tensor(graph.nodes["w_rec"].weight, dtype=torch.float64)[None]
    A = graph.nodes["w_in"]
    I = torch.as_tensor(x @ A.weight.T.astype(np.float64) + A.bias, dtype=torch.float64)
    st = lif_init(1, W.shape[-1], p, dtype=torch.float64)
    out = []
    for t in range(len(x)):
        st = lif_step(st, W, I[t : t + 1], p)
        out.append(st.s[0].numpy())
    return np.stack(out)


def snntorch_spikes(graph, x: np.ndarray) -> np.ndarray:
    """Spikes (T, N) of snnTorch's import (``snntorch.import_nir.import_from_nir``) of
    :func:`snntorch_profile` of the graph, driven by x (T, n_in)."""
    import contextlib
    import io

    import torch

    need("nirtorch", "snntorch")
    imp = need("snntorch.import_nir", "snntorch", "snntorch")
    with contextlib.redirect_stdout(io.StringIO()):  # the importer prints as it parses
        net = imp.import_from_nir(snntorch_profile(graph))
    for m in net.modules():  # start from rest, as a fresh episode: mem = 0
        if hasattr(m, "reset_hidden"):
            m.reset_hidden()
    xt = torch.as_tensor(x, dtype=torch.float32)
    out, state = [], None
    with torch.no_grad():
        for t in range(len(x)):
            y, state = net(xt[t : t + 1], state)
            s = y[0] if isinstance(y, tuple) else y
            out.append(s[0].numpy().astype(np.float64))
    return np.stack(out)


def spike_agreement(a: np.ndarray, b: np.ndarray) -> dict:
    """Agreement of two spike rasters (T, N): per-neuron spike-count correlation (Pearson
    over neurons), fraction of identical (t, i) entries, and of a's spikes that b has too."""
    ca, cb = a.sum(0), b.sum(0)
    corr = float(np.corrcoef(ca, cb)[0, 1]) if ca.std() > 0 and cb.std() > 0 else float("nan")
    both = float((a * b).sum())
    return {
        "count_correlation": corr,
        "identical_fraction": float((a == b).mean()),
        "coincident_fraction": both / max(float(a.sum()), 1.0),
        "rate_biodream": float(a.mean()),
        "rate_other": float(b.mean()),
    }


def profile_spikes(graph, x: np.ndarray) -> np.ndarray:
    """Spikes (T, N) of the equations :func:`snntorch_profile` states, in numpy (float64):
    mem_t = d_m mem_{t-1} + (1 - d_m)(W_in x_t + h) + (1 - d_m)(1 - d_s) W s_{t-1},
    s_t = [mem_t > v_th], then mem_t = 0 where s_t; mem_0 = 0. What snnTorch's import must
    give."""
    prof = snntorch_profile(graph)
    A, L, R = prof.nodes["w_in"], prof.nodes["lif"], prof.nodes["w_rec"]
    beta = 1 - SNNTORCH_DT / np.asarray(L.tau, float)
    th = np.asarray(L.v_threshold, float)
    N = R.weight.shape[0]
    mem, s, out = np.zeros(N), np.zeros(N), []
    for t in range(len(x)):
        mem = beta * mem + A.weight @ x[t] + A.bias + R.weight @ s
        s = (mem > th).astype(float)
        mem = np.where(s > 0, 0.0, mem)
        out.append(s)
    return np.stack(out)

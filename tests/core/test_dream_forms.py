"""The four dream options of SPEC §6a, one at a time against the SPEC §6 dream (float64).

Each option must change what it should and nothing else: the awake game is untouched by all
of them, and within the dream only the variables the option acts on move.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from synthetic import ORACLE_PONG as BASE

from biodream.core.config import resolve
from biodream.core.phases import Streams
from biodream.run.training import train
from biodream.worlds import make_world

SPEC_DREAM = {
    "dream_init": "random",
    "dream_reset_traces": True,
    "dream_reset_eligibility": False,
    "dream_clip": True,
}
DYNAMICS = ("v", "s", "s_hat", "s_bar")


def run(tmp_path: Path, name: str, **phases) -> tuple[Path, dict]:
    sets = [f"phases.{k}={str(v).lower()}" for k, v in {**SPEC_DREAM, **phases}.items()]
    cfg = resolve(
        "authors",
        BASE + sets,
        world="pong-ram",
        realizations=2,
        games=2,
        dtype="float64",
        record=[0, 1],
    )
    d = Path(train(cfg, tmp_path / name, progress=False))
    recs = {}
    for ep in ("game_0", "dream_0", "game_1"):
        with np.load(d / "records" / f"{ep}.npz") as z:
            recs[ep] = {k: z[k] for k in z.files}
    return d, recs


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    return run(tmp_path_factory.mktemp("spec"), "spec")


def same(a: dict, b: dict, keys) -> None:
    for k in keys:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def differ(a: dict, b: dict, k: str) -> None:
    assert not np.array_equal(a[k], b[k], equal_nan=True), f"{k} did not change"


def metrics(d: Path) -> list[dict]:
    with open(d / "metrics.csv") as f:
        return list(csv.DictReader(f))


def test_reset_eligibility_changes_e_only(spec, tmp_path):
    _, s = spec
    _, o = run(tmp_path, "e", dream_reset_eligibility=True)
    same(s["game_0"], o["game_0"], s["game_0"])  # the awake game is untouched
    dyn = [f"{m}.{k}" for m in ("agent", "model") for k in DYNAMICS]
    same(s["dream_0"], o["dream_0"], dyn + ["xi", "action", "agent.pi", "model.dxi_hat"])
    w = s["dream_0"]["action"].tolist().count([-1, -1])
    for m in ("agent", "model"):
        np.testing.assert_array_equal(s["dream_0"][f"{m}.e"][:w], o["dream_0"][f"{m}.e"][:w])
        differ(s["dream_0"], o["dream_0"], f"{m}.e")
    # e_t = (1 - d_m) ŝ_t on every dream step: no memory
    d_m = np.exp(-1.0 / 6.0)
    e, s_hat = o["dream_0"]["agent.e"][w:], o["dream_0"]["agent.s_hat"][w:]
    np.testing.assert_allclose(e, (1 - d_m) * s_hat, rtol=1e-12, atol=1e-15)
    differ(s["dream_0"], o["dream_0"], "agent.W.end")  # the policy gradient sees the new e


def test_inherited_traces_change_the_update_only(spec, tmp_path):
    _, s = spec
    _, o = run(tmp_path, "F", dream_reset_traces=False)
    same(s["game_0"], o["game_0"], s["game_0"])
    keys = [k for k in s["dream_0"] if not k.endswith(".end")]
    same(s["dream_0"], o["dream_0"], keys)  # the dream itself is the same dream
    differ(s["dream_0"], o["dream_0"], "agent.W.end")
    differ(s["dream_0"], o["dream_0"], "agent.R_pi.end")
    np.testing.assert_array_equal(s["dream_0"]["model.W.end"], o["dream_0"]["model.W.end"])


def test_no_clip_is_plain_addition(spec, tmp_path):
    _, s = spec
    _, o = run(tmp_path, "clip", dream_clip=False)
    same(s["game_0"], o["game_0"], s["game_0"])
    w = int((o["dream_0"]["action"][:, 0] < 0).sum())
    for rec, clipped in ((s["dream_0"], True), (o["dream_0"], False)):
        xi, d = rec["xi"], rec["model.dxi_hat"]
        nxt = xi[w:-1] + d[w:]
        if clipped:
            lo, hi = rec["world.xi_low"], rec["world.xi_high"]
            nxt = np.clip(nxt, lo, hi)
        np.testing.assert_allclose(xi[w + 1 :], nxt, rtol=1e-12, atol=1e-12)
    # (that the clip binds in a dream, so the option matters, is shown by test_oracle's
    # dream_clip flip on the authors' dream)


def test_real_start_steps_the_real_world(spec, tmp_path):
    sd, s = spec
    od, o = run(tmp_path, "real", dream_init="real")
    same(s["game_0"], o["game_0"], s["game_0"])
    ph_w, B = 4, 2
    d0 = o["dream_0"]
    assert (d0["action"][:ph_w] == -1).all() and (d0["action"][ph_w:] >= 0).all()
    assert np.isnan(d0["agent.v"][:ph_w]).all() and np.isnan(d0["agent.pi"][:ph_w]).all()
    assert not np.isnan(d0["agent.v"][ph_w:]).any()
    # the warm-up ξ and ξ_0 are the real env's: reset, then T_warmup + 1 NOOP steps, after
    # game 0 of the same world (replayed from the record's actions)
    g0 = o["game_0"]
    streams = Streams(0, [0, 1])
    for b in range(B):
        w = make_world("pong-ram", streams.world_seed(b))
        w.reset()
        for a in g0["action"][:, b]:
            w.step(max(int(a), 0))
        w.reset()
        real = np.stack([w.step(0)[0] for _ in range(ph_w + 1)])
        np.testing.assert_array_equal(d0["xi"][: ph_w + 1, b], real)
    # counted apart from the agent's interactions
    rows_o, rows_s = metrics(od), metrics(sd)
    assert [r["interactions"] for r in rows_o] == [r["interactions"] for r in rows_s]
    assert {r["dream_env_steps"] for r in rows_o} == {str(ph_w + 1)}
    assert {r["dream_env_steps"] for r in rows_s} == {"0"}

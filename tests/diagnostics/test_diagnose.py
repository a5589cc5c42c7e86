"""``biodream diagnose``: a tiny trained run, the command as a user runs it, and the
cosine-with-bootstrap arithmetic against a direct computation."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from conftest import biodream, biodream_here, one_line
from synthetic import SMALL_PONG

from biodream.core.config import resolve
from biodream.diagnostics.dream_effect import cos_boot
from biodream.run.training import train

SMALL = SMALL_PONG


def rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    cfg = resolve("authors", SMALL, world="pong-ram", realizations=2, games=3)
    return Path(train(cfg, tmp_path_factory.mktemp("dg") / "run", progress=False))


def test_diagnose_command(run_dir: Path) -> None:
    p = biodream("diagnose", str(run_dir), "--games", "4", "--horizon", "8", "--plans", "1,4")
    assert p.returncode == 0, p.stderr
    out = run_dir / "diagnose"
    for name in ("horizon.csv", "dreams.csv", "alignment.csv", "diagnose.png"):
        assert (out / name).stat().st_size > 0, name
    hz = rows(out / "horizon.csv")
    assert len(hz) == 8 * 4  # k = 1..8 for each of Pong's 4 variables
    assert all(float(r["rms_error"]) >= 0 for r in hz)
    # persistence at k = 1 is the RMS of the real one-step change: the paddles move
    k1 = [float(r["rms_persistence"]) for r in hz if r["k"] == "1"]
    assert max(k1) > 0
    forms = [r["form"] for r in rows(out / "dreams.csv")]
    assert forms[:4] == ["random", "start", "real", "real, F reset"]
    for r in rows(out / "dreams.csv")[:4]:
        assert 0 <= float(r["steps_ball_in_play"]) <= 13
    al = rows(out / "alignment.csv")
    assert {r["source"] for r in al} == {
        "real (split half)",
        "dream random",
        "dream start",
        "dream real",
        "dream real, F reset",
        "plan n_fut=1",
        "plan n_fut=4",
    }
    for r in al:
        c = float(r["cosine"])
        assert np.isnan(c) or -1 - 1e-9 <= c <= 1 + 1e-9
    # the run itself is untouched: nothing learned into its weights
    assert not (run_dir / "checkpoint" / "state.safetensors.tmp").exists()


def test_diagnose_bad_input(run_dir: Path, tmp_path: Path) -> None:
    for args in (
        [str(tmp_path / "nothing")],
        [str(run_dir), "--plans", "x"],
        [str(run_dir), "--plans", "40"],
        [str(run_dir), "--horizon", "500"],
        [str(run_dir), "--games", "1"],
    ):  # the first as a user runs it, the others in this process
        one_line((biodream if args[0].endswith("nothing") else biodream_here)("diagnose", *args))


def test_cosine_of_expected_updates() -> None:
    """Both cosines against direct loops (the debiased one over pairs of distinct games),
    their intervals around the truth (equal means: 1; orthogonal means: 0), and the plain
    cosine of sample means, which noise biases toward 0."""
    g = np.random.default_rng(1)
    A = g.normal(size=(40, 3, 50)) + 0.5
    Bm = g.normal(size=(30, 3, 50)) + 0.5
    c = cos_boot(A, Bm, 500, np.random.default_rng(0))
    deb, plain = [], []
    for b in range(3):
        X, Y = A[:, b], Bm[:, b]
        ua = np.mean([X[i] @ X[j] for i in range(40) for j in range(40) if i != j])
        ub = np.mean([Y[i] @ Y[j] for i in range(30) for j in range(30) if i != j])
        u, v = X.mean(0), Y.mean(0)
        deb.append(u @ v / np.sqrt(ua * ub))
        plain.append(u @ v / np.linalg.norm(u) / np.linalg.norm(v))
    np.testing.assert_allclose(c["per_realization"], plain, rtol=1e-10)
    assert c["plain"] == pytest.approx(np.mean(plain), rel=1e-10)
    assert c["debiased"] == pytest.approx(np.mean(deb), rel=1e-9)
    assert c["resolved"] == 3
    assert c["debiased_low"] < 1.0 < c["debiased_high"]
    assert c["plain_high"] < 1.0 and c["plain"] < c["debiased"]  # the plain one is biased
    C = g.normal(size=(30, 3, 50))
    C[..., :25] += 0.5
    C[..., 25:] -= 0.5  # a mean orthogonal to A's
    c0 = cos_boot(A, C, 500, np.random.default_rng(0))
    for k in ("plain", "debiased"):
        assert c0[f"{k}_low"] < 0.0 < c0[f"{k}_high"] and abs(c0[k]) < 0.1
    # pure noise: the debiased norms are not resolvable, the plain cosine is near 0
    Z = cos_boot(g.normal(size=(10, 3, 50)), g.normal(size=(10, 3, 50)), 100, g)
    assert abs(Z["plain"]) < 0.3


def test_diagnose_captures_no_equal_update_replays() -> None:
    """A run of the equal-update control: diagnose's captured update must be the one it asks
    for (a plan's, a dream's), not the game's evidence replayed after it."""
    from biodream.diagnostics.dream_effect import capture_config

    cfg = resolve("authors", [*SMALL, "phases.replay_updates=3"], world="pong-ram")
    assert capture_config(cfg, n_fut=2).phases.replay_updates == 0
    assert capture_config(cfg, n_fut=2).phases.n_fut == 2


def test_compare_command(run_dir: Path, tmp_path: Path) -> None:
    """`biodream compare` prints reproduce's table for any conditions and writes it."""
    p = biodream("compare", f"one={run_dir}", f"again={run_dir}", "--out", str(tmp_path / "c"))
    assert p.returncode == 0, p.stderr
    assert "one" in p.stdout and "again" in p.stdout and "p = 1" in p.stdout
    st = rows(tmp_path / "c" / "stats.csv")
    assert [r["condition"] for r in st] == ["one", "again"]
    assert st[0]["auc_mean"] == st[1]["auc_mean"] and st[0]["realizations"] == "2"
    p = biodream("compare", f"n_fut=4={run_dir}", f"b={run_dir}")  # "=" in a label
    assert p.returncode == 0 and "n_fut=4" in p.stdout, p.stderr
    p = biodream(
        "compare", f"one={run_dir}", f"again={run_dir}", "--against", "one", "--from-game", "0",
        "--out", str(tmp_path / "c"),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "c" / "contrasts.txt").read_text()
    assert "again" in text and "+0.000 [" in text and "Holm over 1 contrasts" in text
    for bad in (
        ["x"],
        [f"a={tmp_path}/none"],
        [f"a={run_dir}", f"a={run_dir}"],
        [f"a={run_dir}", "--against", "b"],
        [f"a={run_dir}", f"b={run_dir}", "--against", "a"],  # 3 games: no block from game 50
    ):
        one_line((biodream if bad == ["x"] else biodream_here)("compare", *bad))


def test_watch_dreams_as_the_run_dreams(run_dir: Path, tmp_path: Path) -> None:
    """`biodream dream` on an authors'-preset run shows the authors' dream: its warm-up ξ are
    real, changing states (not a ξ_0 held fixed, as the SPEC dream's warm-up is)."""
    p = biodream("dream", str(run_dir), "--out", str(tmp_path / "w"))
    assert p.returncode == 0, p.stderr
    with np.load(tmp_path / "w" / "dream_xi.npz") as z:
        warm = z["dream_xi"][:4]
    assert not np.allclose(warm, warm[:1])

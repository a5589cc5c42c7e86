"""Issue 30: ``reproduce fig4b`` draws from a trained Fig 4A dreaming run beside its
``--out`` (realization 0: one new game and its dream, nothing learning) instead of training
its own; it trains its own only where there is none (or with ``--no-reuse``), and says
which. Tiny Boxing runs with an untrained encoder."""

from __future__ import annotations

import pytest
from conftest import biodream, biodream_here

from biodream.worlds.encoder_training import make_autoencoder
from biodream.worlds.encoders import save_encoder


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> list[str]:
    """Options of a tiny Boxing panel: 1 realization x 2 games of 20 steps."""
    enc = tmp_path_factory.mktemp("enc") / "boxing"
    code = 4
    model = make_autoencoder("paper", code=code, hidden=(8,))
    save_encoder(enc, model, {"code_min": [-1.0] * code, "code_max": [1.0] * code})
    return ["--preset", "debug", "-B", 1, "--games", 2, "--jobs", 1, "--no-progress",
            "--set", f"world_options.encoder={enc}", "--set", "phases.T=20"]  # fmt: skip


def test_fig4b_draws_from_a_trained_fig4a_dreaming_run(tmp_path, tiny):
    root = tmp_path / "runs"
    p = biodream(
        "reproduce", "fig4a", "--only", "dreaming", *tiny, "--out", root / "fig4a", timeout=600
    )
    assert p.returncode == 0, p.stderr
    p = biodream("reproduce", "fig4b", *tiny, "--out", root / "fig4b", timeout=600)
    assert p.returncode == 0, p.stderr
    src = root / "fig4a" / "dreaming"
    assert f"drawn from the trained fig4a 'dreaming' run {src}" in p.stdout
    d = root / "fig4b" / "dreaming"
    assert (d / "FROM_RUN").read_text().startswith(f"drawn from {src.resolve()}")
    assert not (d / "metrics.csv").exists() and not (d / "weights.safetensors").exists()
    assert sorted(x.name for x in (d / "records").iterdir()) == ["dream_2.npz", "game_2.npz"]
    assert (root / "fig4b" / "fig4b.png").is_file()
    again = biodream_here("reproduce", "fig4b", *tiny, "--out", root / "fig4b")
    assert again.returncode == 0 and "before" in again.stdout and "kept" in again.stdout
    status = biodream_here("reproduce", "fig4b", "--status", "--out", root / "fig4b")
    assert status.returncode == 0 and "drawn" in status.stdout
    assert biodream_here("figure", "fig4b", root / "fig4b").returncode == 0


def test_fig4b_trains_its_own_without_a_fig4a_run(tmp_path, tiny):
    out = tmp_path / "runs" / "fig4b"
    p = biodream("reproduce", "fig4b", *tiny, "--out", out, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "no finished fig4a 'dreaming' run in" in p.stdout and "trains its own" in p.stdout
    assert (out / "dreaming" / "DONE").exists() and not (out / "dreaming" / "FROM_RUN").exists()
    assert (out / "fig4b.png").is_file()

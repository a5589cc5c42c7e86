"""Every figure function draws non-empty PNG + PDF files from synthetic saved runs.

The runs are written here in the exact on-disk format of docs/CONTRACTS.md (config.json,
metrics.csv, records/*.npz); worlds are replaced by a small fake so no emulator is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from synthetic import write_done as write_run

from biodream.core.config import resolve
from biodream.experiments import figures
from biodream.experiments.panels import condition_config, condition_dirs
from biodream.experiments.registry import PANELS
from biodream.experiments.runner import redraw
from biodream.worlds.base import World, WorldSpec


def learning(R: int, G: int, rate: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return -1.5 + 2.0 * (1 - np.exp(-rate * np.arange(G))) + 0.3 * rng.standard_normal((R, G))


def write_panel_runs(panel_name: str, out: Path, R: int = 4, G: int = 300) -> None:
    panel = PANELS[panel_name]
    for i, (label, d) in enumerate(condition_dirs(panel, out).items()):
        cfg = condition_config(panel, label, realizations=R, games=G, preset="debug")
        write_run(d, cfg, learning(R, G, 0.002 * (i + 1), seed=i))


class FakeWorld(World):
    """A 4-variable world whose frames are small images of its ξ."""

    def __init__(self) -> None:
        self.spec = WorldSpec(
            name="fake",
            action_names=("NOOP", "UP", "DOWN"),
            xi_names=("ball_x", "opponent_y", "player_y", "ball_y"),
            xi_offset=np.zeros(4),
            xi_scale=np.full(4, 255.0),
            xi_low=np.zeros(4),
            xi_high=np.full(4, 255.0),
            delta_clip=30.0,
        )
        self.xi = np.zeros(4)

    def reset(self) -> np.ndarray:
        self.xi = np.array([80.0, 100.0, 120.0, 60.0])
        return self.xi.copy()

    def step(self, action: int):
        self.xi = self.xi + np.array([2.0, 0.0, {0: 0.0, 1: -3.0, 2: 3.0}[action], 1.0])
        return self.xi.copy(), 0.0, False

    def frame(self) -> np.ndarray:
        img = np.zeros((40, 32, 3), np.uint8)
        img[int(self.xi[3]) % 40, int(self.xi[0]) % 32] = 255
        return img

    def draw(self, xi: np.ndarray) -> np.ndarray:
        img = np.zeros((40, 32), np.uint8)
        img[int(xi[3]) % 40, int(xi[0]) % 32] = 255
        return img


@pytest.fixture
def fake_world(monkeypatch):
    monkeypatch.setattr(figures, "_make_world", lambda cfg: FakeWorld())


def _step_vars(rng, T: int, B: int, N: int, K: int, D: int) -> dict[str, np.ndarray]:
    data = {}
    for mod in ("agent", "model"):
        data[f"{mod}.v"] = rng.normal(size=(T, B, N))
        data[f"{mod}.s"] = (rng.random((T, B, N)) < 0.05).astype(float)
        for n in ("s_hat", "e", "s_bar"):
            data[f"{mod}.{n}"] = rng.random((T, B, N))
    logits = rng.normal(size=(T, B, K))
    data["agent.pi"] = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    data["model.dxi_hat"] = rng.normal(size=(T, B, D))
    data["model.r_hat"] = rng.normal(size=(T, B))
    data["reward"] = np.zeros((T, B))
    return data


def write_record(
    path: Path,
    lead: int,
    T: int,
    B: int = 1,
    N: int = 16,
    K: int = 3,
    D: int = 4,
    n_fut: int = 0,
    seed: int = 0,
) -> None:
    """One records/*.npz: ``lead`` steps without agent action, then T - lead acting."""
    rng = np.random.default_rng(seed)
    data = _step_vars(rng, T, B, N, K, D)
    data["agent.pi"][:lead] = np.nan  # awake start-up: agent not stepped
    for n in ("v", "s", "s_hat", "e", "s_bar"):
        data[f"agent.{n}"][:lead] = np.nan
    action = rng.integers(0, K, size=(T, B))
    action[:lead] = -1
    data["action"] = action
    data["xi"] = 100 + np.cumsum(rng.normal(size=(T + 1, B, D)), axis=0)
    for mod, shapes in {
        "agent": {"W": (B, N, N), "W_in": (B, N, D), "R_pi": (B, K, N)},
        "model": {"W": (B, N, N), "W_in": (B, N, K + D), "R_xi": (B, D, N), "R_r": (B, 1, N)},
    }.items():
        for n, shape in shapes.items():
            data[f"{mod}.{n}"] = rng.normal(size=shape)
            data[f"{mod}.{n}.end"] = rng.normal(size=shape)
    data["world.xi_offset"] = np.zeros(D)
    data["world.xi_scale"] = np.full(D, 255.0)
    data["world.xi_low"] = np.zeros(D)
    data["world.xi_high"] = np.full(D, 255.0)
    data["world.delta_clip"] = np.array(30.0)
    data["n_startup"] = np.array(lead)
    if n_fut:
        t = np.arange(lead + 2 * n_fut, T - n_fut, 2 * n_fut)
        data["plan.t"] = t
        data["plan.xi"] = data["xi"][t][:, :, None, :] + rng.normal(size=(len(t), B, n_fut + 1, D))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


def write_inspection_run(panel_name: str, out: Path, game: int = 9) -> Path:
    panel = PANELS[panel_name]
    label, d = next(iter(condition_dirs(panel, out).items()))
    cfg = condition_config(panel, label, games=game + 1, preset="debug")
    write_run(d, cfg, learning(1, game + 1, 0.01))
    n_fut = cfg.phases.n_fut
    write_record(d / "records" / f"game_{game}.npz", lead=4, T=44, n_fut=n_fut)
    write_record(d / "records" / f"dream_{game}.npz", lead=4, T=24, seed=1)
    return d


def assert_figure(paths: list[Path], out: Path, name: str) -> None:
    assert {p.name for p in paths} >= {f"{name}.png", f"{name}.pdf"}
    for p in paths:
        assert p.parent == out and p.stat().st_size > 1000, p
    assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / f"{name}.pdf").read_bytes()[:4] == b"%PDF"


@pytest.mark.parametrize("name", ["fig2c", "fig2e", "fig3c", "fig4a", "pong-pixels"])
def test_curve_panels_draw(tmp_path, name):
    write_panel_runs(name, tmp_path)
    assert_figure(figures.draw_panel(name, tmp_path), tmp_path, name)


def test_fig3d_final_reward_vs_nfut(tmp_path):
    write_panel_runs("fig3d", tmp_path)
    assert_figure(figures.draw_panel("fig3d", tmp_path), tmp_path, "fig3d")


def test_curves_from_a_split_run(tmp_path):
    panel = PANELS["fig2c"]
    for label, d in condition_dirs(panel, tmp_path).items():
        cfg = condition_config(panel, label, realizations=5, games=120, preset="debug")
        for lo, hi in ((0, 2), (2, 5)):
            part = cfg.model_copy(update={"realization_offset": lo, "realizations": hi - lo})
            write_run(d / f"part{lo}", part, learning(hi - lo, 120, 0.01, seed=lo))
    assert_figure(figures.draw_panel("fig2c", tmp_path), tmp_path, "fig2c")


def test_curves_with_a_condition_missing_warns(tmp_path):
    write_panel_runs("fig2c", tmp_path)
    import shutil

    shutil.rmtree(tmp_path / "dreaming")
    with pytest.warns(UserWarning, match="no run yet"):
        figures.draw_panel("fig2c", tmp_path)


def test_no_runs_is_a_clear_error(tmp_path):
    with pytest.raises(figures.FigureError, match="none of fig2c"):
        figures.draw_panel("fig2c", tmp_path)


def test_fig2b_raster(tmp_path, fake_world):
    write_inspection_run("fig2b", tmp_path)
    assert_figure(figures.draw_panel("fig2b", tmp_path), tmp_path, "fig2b")


@pytest.mark.parametrize("name", ["fig1d", "fig2a", "fig4b"])
def test_dream_frames(tmp_path, fake_world, name):
    write_inspection_run(name, tmp_path)
    assert_figure(figures.draw_panel(name, tmp_path), tmp_path, name)


def test_fig1c_perception(tmp_path, fake_world):
    write_inspection_run("fig1c", tmp_path, game=0)
    assert_figure(figures.draw_panel("fig1c", tmp_path), tmp_path, "fig1c")


def test_fig3b_planning(tmp_path, fake_world):
    d = write_inspection_run("fig3b", tmp_path)
    with np.load(d / "records" / "game_9.npz") as f:
        assert f["plan.xi"].shape[2] == 5  # fig3b plans n_fut = 4 steps ahead
    assert_figure(figures.draw_panel("fig3b", tmp_path), tmp_path, "fig3b")


def test_planning_figure_needs_plans(tmp_path, fake_world):
    d = write_inspection_run("fig3b", tmp_path)
    write_record(d / "records" / "game_9.npz", lead=4, T=44, n_fut=0)
    with pytest.raises(figures.FigureError, match="no plans"):
        figures.draw_panel("fig3b", tmp_path)


def test_missing_record_is_a_clear_error(tmp_path, fake_world):
    panel = PANELS["fig2b"]
    label, d = next(iter(condition_dirs(panel, tmp_path).items()))
    write_run(d, condition_config(panel, label, games=10, preset="debug"), learning(1, 10, 0.1))
    with pytest.raises(figures.FigureError, match="record="):
        figures.draw_panel("fig2b", tmp_path)


def test_record_of_realization_zero_is_read_from_its_part(tmp_path):
    cfg = resolve("debug", world="pong-ram", realizations=2)
    for lo in (0, 1):
        part = cfg.model_copy(update={"realization_offset": lo, "realizations": 1})
        write_run(tmp_path / f"part{lo}", part, learning(1, 5, 0.1))
        write_record(tmp_path / f"part{lo}" / "records" / "dream_3.npz", 4, 10, seed=lo)
    rec = figures.load_record(tmp_path, "dream")
    with np.load(tmp_path / "part0" / "records" / "dream_3.npz") as f:
        np.testing.assert_array_equal(rec["xi"], f["xi"])
    assert int(rec["game"]) == 3


def test_redraw_writes_figure_and_stats(tmp_path, capsys):
    write_panel_runs("fig2c", tmp_path)
    paths = redraw("fig2c", tmp_path)
    assert tmp_path / "stats.csv" in paths and (tmp_path / "stats.csv").stat().st_size > 0
    assert "Mann-Whitney" in capsys.readouterr().out

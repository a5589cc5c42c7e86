"""A panel from the user's own file: registered with biodream.register_panel, run by
``biodream --plugin FILE reproduce NAME`` as a built-in panel is, without editing biodream."""

from __future__ import annotations

import pytest
from conftest import biodream, one_line

import biodream as bd
from biodream.experiments import registry as panels

PLUGIN = """
import biodream

biodream.register_panel(biodream.Panel(
    name="my-lr-check",
    title="My check: the agent's readout learning rate, halved",
    world="pong-ram",
    conditions={"preset lr": [], "half lr": ["agent.lr_R_pi=0.0005"]},
    realizations=2,
    games=3,
    plot="curves",
    reports="-",
    paper=False,
    preset="debug",
))
"""


def test_a_users_panel_runs_from_its_own_file(tmp_path):
    plugin = tmp_path / "my_panel.py"
    plugin.write_text(PLUGIN)
    listed = biodream("--plugin", plugin, "list")
    assert listed.returncode == 0 and "my-lr-check" in listed.stdout, listed.stderr
    out = tmp_path / "runs"
    p = biodream("--plugin", plugin, "reproduce", "my-lr-check", "--no-progress", "-j", "2",
                 "--out", out)  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    for d in ("preset-lr", "half-lr"):
        assert (out / d / "DONE").exists(), d
        assert len((out / d / "metrics.csv").read_text().splitlines()) == 1 + 2 * 3
    assert '"lr_R_pi": 0.0005' in (out / "half-lr" / "config.json").read_text()
    assert (out / "my-lr-check.png").exists()
    line = one_line(biodream("reproduce", "my-lr-check", "--out", tmp_path / "none"))
    assert "unknown panel 'my-lr-check'" in line
    assert not (tmp_path / "none").exists()


def test_register_panel_refuses_what_it_cannot_run():
    base = panels.get_panel("fig2c")
    with pytest.raises(ValueError, match="built-in"):
        bd.register_panel(base)
    mine = bd.Panel(**{**base.__dict__, "name": "mine-x", "plot": "nonesuch"})
    with pytest.raises(ValueError, match="unknown plot 'nonesuch'"):
        bd.register_panel(mine)
    with pytest.raises(ValueError, match="no condition"):
        bd.register_panel(bd.Panel(**{**base.__dict__, "name": "mine-y", "conditions": {}}))
    assert "mine-x" not in panels.PANELS and "mine-y" not in panels.PANELS

"""A run directory is untrusted input (issue 27): no write outside it through a planted
link, no module it chooses imported, no allocation it sizes beyond the limits, no damage
taken silently, no hang on a FIFO, no traceback; bad command lines refused before anything
is made.

The runs it attacks are made by the ``biodream`` console script (a subprocess), as is the
FIFO case (a hang must end in a timeout, not stop the suite) and the module-choice case
(it needs its own working directory); the other cases run the same command lines in the
test's process (``biodream_here``). Each fails on the code before issue 27.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import ENV, biodream, biodream_here, one_line
from safetensors.torch import load_file, save_file

from biodream.run.directory import run_finished

RUN = ["--preset", "debug", "-B", "1", "--no-progress"]
SECRET = "the user's file, not biodream's\n"


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished 2-game Pong run (checkpoint every game, game 1 and its dream recorded)."""
    d = tmp_path_factory.mktemp("finished") / "run"
    args = ["--games", 2, "--checkpoint-every", 1, "--record", 1, "--start-learn", 0]
    p = biodream("train", *RUN, *args, "--out", d)
    assert p.returncode == 0, p.stderr
    return d


@pytest.fixture
def done(tmp_path, finished) -> Path:
    d = tmp_path / "run"
    shutil.copytree(finished, d)
    return d


@pytest.fixture
def unfinished(done) -> Path:
    """The finished run made unfinished: games 4 (resuming plays games 2 and 3)."""
    cfg = json.loads((done / "config.json").read_text())
    cfg["games"] = 4
    (done / "config.json").write_text(json.dumps(cfg))
    for name in ("DONE", "weights.safetensors", "checkpoint"):
        p = done / name
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return done


def plant(link: Path, target: Path) -> None:
    """A link the attacker left in the run directory, to a file of the user's."""
    target.write_text(SECRET)
    if link.is_dir() and not link.is_symlink():
        shutil.rmtree(link)
    elif os.path.lexists(link):
        link.unlink()
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target)


# --------------------------------------------------------------------------- links


@pytest.mark.parametrize(
    "name",
    ["timing.json.tmp", "checkpoint/state.json.tmp", "DONE.tmp", "reward.png"],
)
def test_resume_writes_through_no_planted_link(tmp_path, unfinished, name):
    # fails before issue 27: the temporary (or reward.png) was opened through the link
    target = tmp_path / "target"
    plant(unfinished / name, target)
    p = biodream_here("train", "--resume", unfinished, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET


def test_resume_truncating_metrics_writes_through_no_link(tmp_path, done):
    # a row beyond the checkpoint (a killed run's): metrics.csv is rewritten via .tmp
    lines = (done / "metrics.csv").read_text().splitlines(keepends=True)
    cells = lines[-1].split(",")
    cells[2] = "5"
    (done / "metrics.csv").write_text("".join([*lines, ",".join(cells)]))
    (done / "DONE").unlink()
    target = tmp_path / "target"
    plant(done / "metrics.csv.tmp", target)
    p = biodream_here("train", "--resume", done, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET


@pytest.mark.parametrize("name", ["checkpoint", "records"])
def test_resume_refuses_a_linked_folder(tmp_path, unfinished, name):
    outside = tmp_path / "outside"
    outside.mkdir()
    if (unfinished / name).exists():
        shutil.rmtree(unfinished / name)
    (unfinished / name).symlink_to(outside, target_is_directory=True)
    cfg = json.loads((unfinished / "config.json").read_text())
    cfg["record"] = [2]
    (unfinished / "config.json").write_text(json.dumps(cfg))
    p = biodream_here("train", "--resume", unfinished, "--no-progress")
    assert "link" in one_line(p)
    assert list(outside.iterdir()) == []


def test_fresh_train_into_a_folder_with_a_planted_config_tmp(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "target"
    plant(out / "config.json.tmp", target)
    p = biodream_here("train", *RUN, "--games", 1, "--out", out)
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET


@pytest.mark.parametrize("name", ["dream", "dream/dream_strip.png"])
def test_dream_writes_through_no_link(tmp_path, done, name):
    target = tmp_path / "target"
    if name == "dream":
        outside = tmp_path / "outside"
        outside.mkdir()
        (done / "dream").symlink_to(outside, target_is_directory=True)
        p = biodream_here("dream", done)
        assert "link" in one_line(p)
        assert list(outside.iterdir()) == []
    else:
        plant(done / name, target)
        p = biodream_here("dream", done)
        assert p.returncode == 0, p.stderr
        assert target.read_text() == SECRET


@pytest.mark.parametrize("command", ["diagnose", "export"])
def test_diagnose_and_export_write_into_no_linked_folder(tmp_path, done, command):
    outside = tmp_path / "outside"
    outside.mkdir()
    sub = {"diagnose": "diagnose", "export": "nir"}[command]
    (done / sub).symlink_to(outside, target_is_directory=True)
    args = ["--games", 2, "--horizon", 5, "--plans", 1, "--no-progress"]
    args = args if command == "diagnose" else []
    p = biodream_here(command, done, *args)
    assert "link" in one_line(p)
    assert list(outside.iterdir()) == []


def test_stats_writes_through_no_cost_json_link(tmp_path, done):
    target = tmp_path / "target"
    plant(done / "cost.json", target)
    p = biodream_here("stats", done)
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET
    assert json.loads((done / "cost.json").read_text())  # the report, in the run directory


@pytest.mark.parametrize("name", ["stats.txt", "fig2c.png"])
def test_figure_writes_through_no_link(tmp_path, finished, name):
    out = tmp_path / "fig2c"
    for cond in ("no-dreaming", "dreaming"):
        shutil.copytree(finished, out / cond)
    target = tmp_path / "target"
    plant(out / name, target)
    p = biodream_here("figure", "fig2c", out)
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET


def test_sweep_writes_through_no_summary_link(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    target = tmp_path / "target"
    plant(out / "summary.csv", target)
    p = biodream_here("sweep", "--grid", "seed=1", *RUN, "--games", 1, "--out", out, "--jobs", 1)
    assert p.returncode == 0, p.stderr
    assert target.read_text() == SECRET


# --------------------------------------------------------------------------- imports


def _rehash(d: Path) -> None:
    """What an attacker does after editing config.json: recompute every checksum (they
    are not signatures), so that only the import guard stands."""
    from safetensors import safe_open

    from biodream.run.checkpoints import digest
    from biodream.run.directory import config_hash, done_record

    path = d / "checkpoint" / "state.safetensors"
    t = load_file(str(path))
    with safe_open(str(path), "pt") as f:
        meta = dict(f.metadata())
    meta["config_sha256"] = config_hash(d)
    meta["sha256"] = digest(t, meta)
    save_file(t, str(path), metadata=meta)
    (d / "DONE").write_text(done_record(d))


def test_a_run_directory_cannot_choose_a_module_to_import(tmp_path, done):
    cfg = json.loads((done / "config.json").read_text())
    cfg["world"] = "gym:evil_world:Evil-v0"
    (done / "config.json").write_text(json.dumps(cfg))
    _rehash(done)
    marker = tmp_path / "PWNED"
    (done / "evil_world.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    p = subprocess.run(
        [sys.executable, "-m", "biodream.cli", "dream", "."],
        cwd=done,
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert not marker.exists()
    assert "installed module" in one_line(p)


def test_an_unknown_gym_module_is_one_line(tmp_path):
    p = biodream_here("train", *RUN, "--world", "gym:nosuchmodule:Foo-v0", "--out", tmp_path / "r")
    assert "nosuchmodule" in one_line(p)
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- sizes


@pytest.mark.parametrize(
    "world, key",
    [("pong-pixels", "world_options.dim=100000"), ("pong-ram", "phases.T=1000000000000")],
)
def test_sizes_a_config_sets_are_bounded(tmp_path, world, key):
    p = biodream_here("train", *RUN, "--world", world, "--set", key, "--out", tmp_path / "r")
    assert "limit" in one_line(p)


def test_sizes_read_from_a_run_directory_are_bounded(done):
    cfg = json.loads((done / "config.json").read_text())
    cfg["phases"]["T"] = 10**9
    (done / "config.json").write_text(json.dumps(cfg))
    assert "limit" in one_line(biodream_here("train", "--resume", done, "--no-progress"))


def _bomb(path: Path) -> None:
    """An npz whose 'action' header claims 2**33 int64 values (64 GiB) over a few bytes."""
    import zipfile

    header = {"descr": "<i8", "fortran_order": False, "shape": (2**33, 1)}
    buf = __import__("io").BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("action.npy", buf.getvalue() + b"\0" * 64)


def test_a_record_claiming_a_huge_array_is_refused(tmp_path, finished):
    out = tmp_path / "fig1c"
    shutil.copytree(finished, out / "awake")
    for npz in (out / "awake" / "records").glob("game_*.npz"):
        _bomb(npz)
    assert "record" in one_line(biodream_here("figure", "fig1c", out))


# --------------------------------------------------------------------------- damage


def _edit_reward(d: Path) -> None:
    lines = (d / "metrics.csv").read_text().splitlines(keepends=True)
    cells = lines[1].split(",")
    cells[4] = "99.0"
    lines[1] = ",".join(cells)
    (d / "metrics.csv").write_text("".join(lines))


def test_an_edited_covered_metrics_row_is_refused_on_resume(done):
    _edit_reward(done)
    (done / "DONE").unlink()
    p = biodream_here("train", "--resume", done, "--no-progress")
    assert "edited" in one_line(p)


@pytest.mark.parametrize("damage", ["truncate-weights", "flip-checkpoint", "edit-metrics"])
def test_a_damaged_finished_run_is_not_done(done, damage):
    assert run_finished(done)
    if damage == "truncate-weights":
        w = done / "weights.safetensors"
        w.write_bytes(w.read_bytes()[:-8])
    elif damage == "flip-checkpoint":
        c = done / "checkpoint" / "state.safetensors"
        b = bytearray(c.read_bytes())
        b[-3] ^= 0xFF
        c.write_bytes(bytes(b))
    else:
        _edit_reward(done)
    assert not run_finished(done)


def _flip_weights(d: Path) -> None:
    w = d / "weights.safetensors"
    b = bytearray(w.read_bytes())
    b[-3] ^= 0xFF
    w.write_bytes(bytes(b))


def _nan_weights(d: Path) -> None:
    w = d / "weights.safetensors"
    t = load_file(str(w))
    t["agent.W"][0, 0, 1] = float("nan")
    save_file(t, str(w))


def _scalar_weights(d: Path) -> None:
    w = d / "weights.safetensors"
    t = load_file(str(w))
    t["agent.W"] = torch.tensor(0.5)
    save_file(t, str(w))


def _edit_seed(d: Path) -> None:
    cfg = json.loads((d / "config.json").read_text())
    cfg["seed"] += 1
    (d / "config.json").write_text(json.dumps(cfg))


def _flip_checkpoint_only(d: Path) -> None:
    (d / "weights.safetensors").unlink()
    c = d / "checkpoint" / "state.safetensors"
    b = bytearray(c.read_bytes())
    b[-3] ^= 0xFF
    c.write_bytes(bytes(b))


@pytest.mark.parametrize(
    "damage", [_flip_weights, _nan_weights, _scalar_weights, _edit_seed, _flip_checkpoint_only]
)
@pytest.mark.parametrize("command", ["dream", "export"])
def test_dream_and_export_refuse_damaged_weights(tmp_path, done, damage, command):
    if command == "export" and damage is _flip_checkpoint_only:
        pytest.skip("export reads weights.safetensors only")
    damage(done)
    one_line(biodream_here(command, done, "--out", tmp_path / "o"))


def test_figure_refuses_a_damaged_record_instead_of_drawing_noops(tmp_path, finished):
    out = tmp_path / "fig1c"
    shutil.copytree(finished, out / "awake")
    for npz in (out / "awake" / "records").glob("game_*.npz"):
        b = bytearray(npz.read_bytes())
        b[len(b) // 2] ^= 0xFF
        npz.write_bytes(bytes(b))
    assert "record" in one_line(biodream_here("figure", "fig1c", out))


def test_figure_ignores_a_record_not_named_by_a_game(tmp_path, finished):
    out = tmp_path / "fig1c"
    shutil.copytree(finished, out / "awake")
    shutil.copy(
        out / "awake" / "records" / "game_1.npz", out / "awake" / "records" / "game_abc.npz"
    )
    p = biodream_here("figure", "fig1c", out)
    assert p.returncode == 0, p.stderr


def test_figure_on_a_record_missing_a_key(tmp_path, finished):
    out = tmp_path / "fig1c"
    shutil.copytree(finished, out / "awake")
    npz = out / "awake" / "records" / "game_1.npz"
    data = dict(np.load(npz))
    del data["action"]
    with open(npz, "wb") as f:
        np.savez(f, **data)
    assert "action" in one_line(biodream_here("figure", "fig1c", out))


# --------------------------------------------------------------------------- tracebacks, hangs


def test_malformed_timing_blocks_do_not_stop_a_resume(done):
    (done / "DONE").unlink()  # resumed from its checkpoint: timing.json is read back
    (done / "timing.json").write_text(
        json.dumps({"seconds": 1, "sessions": 1, "games": 2, "blocks": [[0], "x", [1, 2]]})
    )
    p = biodream_here("train", "--resume", done, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert run_finished(done)


def test_compare_on_a_header_only_metrics_csv(tmp_path, done):
    m = done / "metrics.csv"
    m.write_text(m.read_text().splitlines()[0] + "\n")
    assert "no game" in one_line(biodream_here("compare", f"a={done}"))


def test_stats_on_garbage_metrics(done):
    m = done / "metrics.csv"
    lines = m.read_text().splitlines()
    m.write_text(lines[0] + "\n" + ",".join(["x"] * len(lines[0].split(","))) + "\n")
    one_line(biodream_here("stats", done))


@pytest.mark.parametrize(
    "name, command",
    [
        ("config.json", ["train", "--resume", "{d}", "--no-progress"]),
        ("weights.safetensors", ["dream", "{d}"]),
        ("metrics.csv", ["compare", "a={d}"]),
    ],
)
def test_a_fifo_is_refused_not_waited_on(done, name, command):
    (done / name).unlink()
    os.mkfifo(done / name)
    p = biodream(*[c.format(d=done) for c in command], timeout=120)
    assert "regular file" in one_line(p)


def test_resume_of_a_finished_run_that_lost_a_row_keeps_done(done):
    lines = (done / "metrics.csv").read_text().splitlines(keepends=True)
    (done / "metrics.csv").write_text("".join(lines[:-1]))
    one_line(biodream_here("train", "--resume", done, "--no-progress"))
    assert (done / "DONE").exists()


def test_figure_changes_nothing_before_refusing_a_stats_txt_folder(tmp_path, finished):
    out = tmp_path / "fig2c"
    for cond in ("no-dreaming", "dreaming"):
        shutil.copytree(finished, out / cond)
    assert biodream_here("figure", "fig2c", out).returncode == 0
    before = os.stat(out / "fig2c.png")
    (out / "stats.txt").unlink()
    (out / "stats.txt").mkdir()
    one_line(biodream_here("figure", "fig2c", out))
    after = os.stat(out / "fig2c.png")
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


# --------------------------------------------------------------------------- command lines


@pytest.mark.parametrize(
    "args",
    [
        ["train", "--preset", "", "--games", "1", "--out", "{t}/r"],
        ["train", "--preset", "debug", "--games", "1", "--out", ""],
        ["reproduce", "fig2c", "--status", "--out", "{t}/file"],
        [
            "train",
            "--preset",
            "debug",
            "--games",
            "1",
            "--tensorboard",
            "{t}/file",
            "--out",
            "{t}/r",
        ],
        "reproduce fig2c --preset debug --games 1 -B 1 --tensorboard {t}/file --out {t}/r".split(),
        "sweep --grid model.lr_W=0.001,0.002 --preset debug --games 1 --tensorboard {t}/file "
        "--out {t}/r".split(),
    ],
)
def test_bad_command_lines_are_refused_up_front(tmp_path, args):
    (tmp_path / "file").write_text("x")
    p = biodream(*[a.format(t=tmp_path) for a in args], "--no-progress", cwd=tmp_path)
    line = one_line(p)
    if "--tensorboard" in args:  # every command checks it the same way, before any training
        assert "not a folder" in line
    assert not (tmp_path / "r").exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize(
    "args",
    [
        ["--games", "0"],
        ["--preset", "nope"],
        ["--set", "bad=1"],
        ["--set", "agent.N=0"],
        ["--set", "world_options.nonsense=1"],
    ],
)
def test_reproduce_makes_no_folder_for_a_bad_config(tmp_path, args):
    p = biodream_here("reproduce", "fig2c", "--preset", "debug", *args, "--out", tmp_path / "R")
    one_line(p)
    assert not (tmp_path / "R").exists()


def test_dream_from_step_out_of_range_makes_no_folder(tmp_path, done):
    p = biodream_here("dream", done, "--from-step", 1000, "--out", tmp_path / "D")
    assert "from-step" in one_line(p)
    assert not (tmp_path / "D").exists()


def test_a_figure_refuses_the_folder_of_another_panel(tmp_path, finished):
    out = tmp_path / "fig2c"
    for cond in ("no-dreaming", "dreaming"):
        shutil.copytree(finished, out / cond)
    assert biodream_here("figure", "fig2c", out).returncode == 0
    before = (out / "stats.txt").read_bytes()
    assert "fig2c" in one_line(biodream_here("figure", "fig3d", out))
    assert (out / "stats.txt").read_bytes() == before


@pytest.mark.parametrize("attack", ["shadow-step", "wrong-length"])
def test_a_crafted_gym_state_is_refused_in_one_line(tmp_path, attack):
    from safetensors import safe_open

    from biodream.run.checkpoints import digest

    d = tmp_path / "cartpole"
    args = ["--world", "gym:CartPole-v1", "--set", "phases.T_startup=0", "--games", 3]
    p = biodream_here("train", *RUN, *args, "--checkpoint-every", 1, "--out", d)
    assert p.returncode == 0, p.stderr
    (d / "DONE").unlink()
    (d / "weights.safetensors").unlink()
    path = d / "checkpoint" / "state.safetensors"
    t = load_file(str(path))
    with safe_open(str(path), "pt") as f:
        meta = dict(f.metadata())
    raw = bytes(t["world.0"].numpy().tobytes())
    tag, state = raw[:8], json.loads(raw[8:])
    if attack == "shadow-step":
        state["layers"][0]["step"] = 1  # an int where the wrapper's method is
    else:
        state["xi"] = {"__nd__": "<f8", "shape": [2], "data": [0.0, 0.0]}
    t["world.0"] = torch.frombuffer(bytearray(tag + json.dumps(state).encode()), dtype=torch.uint8)
    meta["games_done"] = "2"  # so that a game is played from the crafted state
    meta.pop("metrics_sha256", None)
    meta["sha256"] = digest(t, meta)
    save_file(t, str(path), metadata=meta)
    assert "checkpoint" in one_line(biodream_here("train", "--resume", d, "--no-progress"))


@pytest.mark.parametrize("attack", ["garbage-ale", "short-head"])
def test_a_crafted_atari_state_is_refused_in_one_line(tmp_path, attack):
    """Issue 27: an Atari world state in a checkpoint whose checksum was recomputed (the
    ALE's own bytes replaced by garbage, or a head length past the end) is one line, never
    the emulator's SystemError traceback."""
    from safetensors import safe_open

    from biodream.run.checkpoints import digest

    d = tmp_path / "pong"
    args = ["--world", "pong-ram", "--set", "phases.T=5", "--set", "phases.T_startup=2"]
    p = biodream_here("train", *RUN, *args, "--games", 3, "--checkpoint-every", 1, "--out", d)
    assert p.returncode == 0, p.stderr
    (d / "DONE").unlink()
    (d / "weights.safetensors").unlink()
    path = d / "checkpoint" / "state.safetensors"
    t = load_file(str(path))
    with safe_open(str(path), "pt") as f:
        meta = dict(f.metadata())
    raw = bytes(t["world.0"].numpy().tobytes())
    k = len(b"BDALE1")  # magic, head length (4 bytes), head, the ALE's bytes
    n = int.from_bytes(raw[k : k + 4], "little")
    if attack == "garbage-ale":
        raw = raw[: k + 4 + n] + bytes(range(256)) * 4
    else:
        raw = raw[:k] + (10**6).to_bytes(4, "little") + raw[k + 4 :]
    t["world.0"] = torch.frombuffer(bytearray(raw), dtype=torch.uint8)
    meta["games_done"] = "2"
    meta.pop("metrics_sha256", None)
    meta["sha256"] = digest(t, meta)
    save_file(t, str(path), metadata=meta)
    p = biodream_here("train", "--resume", d, "--no-progress")
    assert "Traceback" not in p.stderr
    if p.returncode != 0:
        assert "checkpoint" in one_line(p)
    else:  # refused as untrusted: the world restarts from its seed, and says so
        assert "restarts from its seed" in p.stderr


# --------------------------------------------------------------------------- encoder, diagnose

ENCODER_FILES = [
    "encoder.safetensors",
    "encoder.json",
    "metrics.json",
    "curve.png",
    "reconstructions.png",
]
ENCODER = ["encoder", "train", "--world", "boxing", "--frames", 40, "--epochs", 1]


def test_encoder_train_writes_through_no_planted_link(tmp_path):
    from biodream.worlds.encoders import load_encoder

    out = tmp_path / "enc"
    targets = {name: tmp_path / f"user-{name}" for name in ENCODER_FILES}
    for name, target in targets.items():
        plant(out / name, target)
    p = biodream_here(*ENCODER, "--out", out)
    assert p.returncode == 0, p.stderr
    for name, target in targets.items():
        assert target.read_text() == SECRET, name
        assert (out / name).is_file() and not (out / name).is_symlink(), name
    load_encoder(out)  # what took the links' place is the encoder


def test_encoder_train_refuses_a_folder_where_a_file_belongs_before_training(tmp_path):
    out = tmp_path / "enc"
    (out / "curve.png").mkdir(parents=True)
    assert "curve.png" in one_line(biodream_here(*ENCODER, "--out", out))
    assert [p.name for p in out.iterdir()] == ["curve.png"]  # nothing trained, nothing written


def test_save_encoder_writes_through_no_link(tmp_path):
    from biodream.worlds.encoder_training import make_autoencoder
    from biodream.worlds.encoders import load_encoder, save_encoder

    model = make_autoencoder("paper", (16, 12), code=4, hidden=(8,))
    out = tmp_path / "enc"
    for name in ("encoder.safetensors", "encoder.json"):
        plant(out / name, tmp_path / f"user-{name}")
    save_encoder(out, model, {"note": "x"})
    for name in ("encoder.safetensors", "encoder.json"):
        assert (tmp_path / f"user-{name}").read_text() == SECRET
        assert not (out / name).is_symlink()
    assert load_encoder(out)[1] == {"note": "x"}


HORIZON = "k,variable,rms_error,rms_persistence,branches\n1,ball_x,0.5,0.7,4\n2,ball_x,0.6,0.9,4\n"
ALIGNMENT = (
    "update,source,cosine,ci_low,ci_high\n"
    "W,real (split half),0.9,0.8,1.0\nR_pi,real (split half),0.8,0.7,0.9\n"
)


def _unblock(fifo: Path, after: float) -> None:
    """Open ``fifo`` for writing after ``after`` s, so a reader waiting on it (the code
    before issue 27) ends its wait and the test fails instead of hanging."""
    import time

    time.sleep(after)
    try:
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
    except OSError:  # nobody reads it: nobody waits
        pass


@pytest.mark.parametrize("damage", ["garbage", "no column", "not a number", "empty", "fifo"])
def test_diagnose_reads_its_tables_back_safely(tmp_path, damage):
    """The figure of ``diagnose`` reads back the CSVs it wrote: through safe_io (never a
    wait on a FIFO), and a table that is not what was written is one line, no figure."""
    import threading
    import time
    from types import SimpleNamespace

    from biodream.diagnostics.dream_effect import diagnose_figure
    from biodream.run.safe_io import RunError

    out = tmp_path / "diagnose"
    out.mkdir()
    (out / "alignment.csv").write_text(ALIGNMENT)
    horizon = out / "horizon.csv"
    if damage == "garbage":
        horizon.write_bytes(b"\x00\xff" + bytes(range(1, 200)) * 20)
    elif damage == "no column":
        horizon.write_text(HORIZON.replace("rms_error", "rms"))
    elif damage == "not a number":
        horizon.write_text(HORIZON.replace("0.6", "abc"))
    elif damage == "empty":
        horizon.write_text("")
    else:
        os.mkfifo(horizon)
        threading.Thread(target=_unblock, args=(horizon, 5.0), daemon=True).start()
    cfg = SimpleNamespace(world="pong-ram", realizations=1)
    t0 = time.monotonic()
    with pytest.raises(RunError) as err:
        diagnose_figure(out, cfg, "weights.safetensors")  # type: ignore[arg-type]
    assert time.monotonic() - t0 < 3
    assert "horizon.csv" in str(err.value) and "\n" not in str(err.value)
    assert not (out / "diagnose.png").exists()


def test_diagnose_figure_from_good_tables(tmp_path):
    from types import SimpleNamespace

    from biodream.diagnostics.dream_effect import diagnose_figure

    out = tmp_path / "diagnose"
    out.mkdir()
    (out / "horizon.csv").write_text(HORIZON)
    (out / "alignment.csv").write_text(ALIGNMENT)
    cfg = SimpleNamespace(world="pong-ram", realizations=1)
    assert diagnose_figure(out, cfg, "weights.safetensors").is_file()  # type: ignore[arg-type]


# --------------------------------------------------------------------------- bench, sweep


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    "timing",
    [
        "{not json",
        "[1, 2]",
        json.dumps({"blocks": "x"}),
        json.dumps({"blocks": [[0]]}),
        json.dumps({"blocks": [[0, 1, "fast"]]}),
        '{"blocks": [[0, 1, NaN]]}',
        json.dumps({"blocks": [[0, 1, -3.0]]}),
    ],
)
def test_bench_trend_on_a_malformed_timing_json(tmp_path, done, timing):
    """A damaged timing.json: one line, exit 2, before anything is measured; the run
    directory is as it was and no report is written."""
    (done / "timing.json").write_text(timing)
    before = _tree(done)
    report = tmp_path / "trend.txt"
    p = biodream_here("bench", "--trend", done, "--games", 1, "--out", report)
    assert "timing.json: damaged" in one_line(p)
    assert p.stdout == ""
    assert _tree(done) == before and not report.exists()


SWEEP = ["sweep", *RUN, "--games", 1, "--world", "pong-pixels"]


@pytest.mark.parametrize(
    "grid,needle",
    [
        ("world_options.dim=8,100000", "world_options.dim"),
        ("phases.T=10,1000000000", "phases.T"),
        ("games=1,0", "nothing to train"),
        ("world=pong-pixels,nosuch", "unknown world"),
        ("world_options.nonsense=3", "unknown option"),
    ],
)
def test_a_bad_sweep_grid_leaves_nothing_behind(tmp_path, grid, needle):
    """A grid point that training would refuse is refused before any folder is made: no
    empty --out left behind, and in an existing --out nothing new."""
    out = tmp_path / "sweep"
    line = one_line(biodream_here(*SWEEP, "--grid", grid, "--out", out))
    assert needle in line and "grid point" in line
    assert not out.exists()
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    one_line(biodream_here(*SWEEP, "--grid", grid, "--out", out))
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


# ------------------------------------------------------------------ refusals leave no trace


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder)."""
    return {
        str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
        for p in sorted(root.rglob("*"))
    }


def test_a_refused_reproduce_leaves_the_panel_folder_as_it_found_it(tmp_path, finished):
    """A panel folder whose condition holds a run of another config is refused, and no
    lock file (nor anything else) is left behind."""
    out = tmp_path / "fig2c"
    shutil.copytree(finished, out / "no-dreaming")
    before = _tree(tmp_path)
    line = one_line(biodream_here("reproduce", "fig2c", "-B", 3, "--games", 6, "--preset",
                                  "debug", "--no-progress", "--out", out))  # fmt: skip
    assert "holds a run with another config" in line
    assert _tree(tmp_path) == before


def test_a_refused_sweep_makes_no_folder(tmp_path):
    """A grid value too long for a folder name is refused, and the sweep's --out (with its
    lock file) is not left behind."""
    out = tmp_path / "new" / "sweep"
    value = "1." + "0" * 300
    p = biodream_here("sweep", "--preset", "debug", "--no-progress", "--games", 2, "-B", 1,
                      "--grid", f"agent.c_y={value}", "--out", out)  # fmt: skip
    one_line(p)
    assert list(tmp_path.iterdir()) == []


def test_status_does_not_wait_on_a_fifo_metrics_csv(tmp_path, finished):
    """`reproduce --status` reads metrics.csv through the bounded, non-blocking reader: a
    FIFO there is shown, never waited on."""
    out = tmp_path / "fig2c"
    shutil.copytree(finished, out / "dreaming")
    (out / "dreaming" / "metrics.csv").unlink()
    os.mkfifo(out / "dreaming" / "metrics.csv")
    p = biodream("reproduce", "fig2c", "--status", "--out", out, timeout=60)
    assert p.returncode == 0, p.stderr
    assert "dreaming" in p.stdout


def test_bench_trend_refuses_a_timing_json_of_random_bytes(done):
    """Random bytes in timing.json get the one line every other damaged timing file gets."""
    junk = bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8))
    (done / "timing.json").write_bytes(junk)
    line = one_line(biodream_here("bench", "--trend", done, "--games", 1))
    assert "timing.json: damaged" in line and "the run itself is untouched" in line
    assert (done / "timing.json").read_bytes() == junk


def test_a_record_with_one_huge_member_is_refused_before_it_is_read(tmp_path, finished):
    """A small npz whose one member inflates past the one-array limit (a zip bomb) is
    refused from its headers, before anything of that size is allocated."""
    import zipfile

    from biodream.run.safe_io import RECORD_MEMBER_LIMIT

    out = tmp_path / "fig1c"
    shutil.copytree(finished, out / "awake")
    npz = out / "awake" / "records" / "game_1.npz"
    n = RECORD_MEMBER_LIMIT + 2**20
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1, np.uint8))
    header["shape"] = (n,)
    with (
        zipfile.ZipFile(npz, "w", zipfile.ZIP_DEFLATED) as z,
        z.open("frame.npy", "w", force_zip64=True) as m,
    ):
        np.lib.format.write_array_header_1_0(m, header)
        zeros = bytes(2**24)
        for _ in range(n // len(zeros) + 1):
            m.write(zeros)
    assert npz.stat().st_size < 2**21
    line = one_line(biodream_here("figure", "fig1c", out))
    assert "limit for one array" in line

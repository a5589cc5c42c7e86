"""Run directories nobody can break or hijack (issue 11): no code from a checkpoint, one
writer at a time, workers that die with ``reproduce``, every damaged or edited file refused
with one line, and bad command lines refused before anything is written.

On tiny ``--preset debug`` runs. What is about processes (workers, signals, a second
process, a full disk) runs the ``biodream`` console script as a user does (a subprocess),
as do the fixtures that make the runs attacked; the refusals run the same command lines in
the test's process (``biodream_here``).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import BIODREAM, ENV, biodream, biodream_here, one_line, start
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from biodream.core.config import load_config
from biodream.experiments.scheduling import copy_run, finished_runs, reuse_finished
from biodream.run.checkpoints import digest
from biodream.run.directory import lock_run, run_finished
from biodream.run.safe_io import RunError
from biodream.worlds.gym_world import STATE_PICKLE

B = 2
RUN = ["--preset", "debug", "-B", str(B), "--checkpoint-every", "3", "--no-progress"]
CARTPOLE = ["--world", "gym:CartPole-v1", "--set", "phases.T_startup=0", "--start-learn", "0"]


def files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in d.rglob("*") if p.is_file()}


def rows(d: Path) -> int:
    try:
        return max(0, (d / "metrics.csv").read_text().count("\n") - 1)
    except (FileNotFoundError, NotADirectoryError):
        return -1


def wait_for(p: subprocess.Popen, ready, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while p.poll() is None and not ready():
        assert time.monotonic() - t0 < timeout, "not there in time"
        time.sleep(0.01)


def games_done(d: Path) -> int:
    return json.loads((d / "checkpoint" / "state.json").read_text())["games_done"]


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> Path:
    """A Pong run of 12 games stopped by Ctrl-C after a few: its checkpoint < 12 games."""
    d = tmp_path_factory.mktemp("stopped") / "run"
    p = start("train", *RUN, "--games", 12, "--out", d)
    wait_for(p, lambda: rows(d) >= 2 * B)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130 and 2 <= games_done(d) < 12
    return d


@pytest.fixture
def unfinished(tmp_path, stopped) -> Path:
    d = tmp_path / "run"
    shutil.copytree(stopped, d)
    return d


@pytest.fixture(scope="module")
def cartpole(tmp_path_factory) -> Path:
    """A finished CartPole run (10 games, checkpoint every 5)."""
    d = tmp_path_factory.mktemp("cartpole") / "run"
    p = biodream("train", *RUN, *CARTPOLE, "--games", 10, "--checkpoint-every", 5, "--out", d)
    assert p.returncode == 0, p.stderr
    return d


def rewrite_checkpoint(d: Path, edit_tensors=None, edit_meta=None, rehash=True) -> None:
    """Edit the checkpoint as an attacker would: change it, then recompute its digest."""
    path = d / "checkpoint" / "state.safetensors"
    t = load_file(str(path))
    with safe_open(str(path), "pt") as f:
        meta = dict(f.metadata())
    if edit_tensors:
        edit_tensors(t)
    if edit_meta:
        edit_meta(meta)
    if rehash and "sha256" in meta:
        meta["sha256"] = digest(t, meta)
    save_file(t, str(path), metadata=meta)


class Payload:
    """Unpickling it creates the file ``marker`` (what a hostile pickle could do)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _as_tensor(b: bytes):
    import torch

    return torch.frombuffer(bytearray(b), dtype=torch.uint8)


# --------------------------------------------------------------------------- security


@pytest.mark.parametrize("form", ["tagged", "legacy"])
def test_crafted_pickle_in_a_checkpoint_never_runs(tmp_path, cartpole, form):
    d = tmp_path / "run"
    shutil.copytree(cartpole, d)
    (d / "DONE").unlink()
    (d / "weights.safetensors").unlink()
    marker = tmp_path / "marker"
    evil = pickle.dumps(Payload(marker))
    state = STATE_PICKLE + evil if form == "tagged" else evil

    def plant(t):
        t["world.0"] = _as_tensor(state)

    # games 5..9 are replayed: the crafted metadata drops the checksum of the 10 games' rows
    rewrite_checkpoint(d, plant, lambda m: m.update(games_done="5") or m.pop("metrics_sha256"))
    p = biodream_here("train", "--resume", d, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert not marker.exists()  # nothing ran
    assert "--trust-pickle" in p.stderr and "Traceback" not in p.stderr
    assert run_finished(d) and rows(d) == 10 * B
    assert json.loads((d / "checkpoint" / "state.json").read_text())["exact_world"] is False


def test_the_crafted_pickle_is_live_with_trust_pickle(tmp_path, cartpole):
    """The same payload does run once the user says --trust-pickle (so the test above
    could fail): the run is then refused with one line."""
    d = tmp_path / "run"
    shutil.copytree(cartpole, d)
    (d / "DONE").unlink()
    marker = tmp_path / "marker"
    state = STATE_PICKLE + pickle.dumps(Payload(marker))
    rewrite_checkpoint(d, lambda t: t.update({"world.0": _as_tensor(state)}))
    line = one_line(biodream_here("train", "--resume", d, "--trust-pickle", "--no-progress"))
    assert marker.exists() and "checkpoint" in line


def test_a_pickle_in_an_atari_checkpoint_is_refused(tmp_path, unfinished):
    marker = tmp_path / "marker"
    evil = pickle.dumps(Payload(marker))
    rewrite_checkpoint(unfinished, lambda t: t.update({"world.0": _as_tensor(evil)}))
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert not marker.exists() and "checkpoint" in line
    assert files(unfinished) == before


def test_a_gymnasium_world_resumes_exactly_without_pickle(tmp_path, cartpole):
    """CartPole's state is plain data: kill and resume writes the uninterrupted rows."""
    state = cartpole / "checkpoint" / "state.safetensors"
    assert load_file(str(state))["world.0"].numpy().tobytes().startswith(b"BDGYMJ1")
    e = tmp_path / "run"
    p = start("train", *RUN, *CARTPOLE, "--games", 10, "--checkpoint-every", 5, "--out", e)
    wait_for(p, lambda: (e / "checkpoint" / "state.json").exists())
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert p.returncode == -signal.SIGKILL and games_done(e) == 5
    assert biodream_here("train", "--resume", e, "--no-progress").returncode == 0
    assert (e / "metrics.csv").read_bytes() == (cartpole / "metrics.csv").read_bytes()
    assert (e / "weights.safetensors").read_bytes() == (
        cartpole / "weights.safetensors"
    ).read_bytes()


# --------------------------------------------------------------------------- edited files


def _truncate(b: bytes) -> bytes:
    return b[: len(b) // 2]


def _flip_data(b: bytes) -> bytes:  # one bit in the tensor data, the header intact
    i = len(b) - 100
    return b[:i] + bytes([b[i] ^ 1]) + b[i + 1 :]


def _bad_header(b: bytes) -> bytes:
    return b"\xff" * 8 + b[8:]


@pytest.mark.parametrize(
    "damage",
    [_truncate, _flip_data, _bad_header, lambda b: b""],
    ids=["truncated", "one-bit-flipped", "bad-header", "empty"],
)
def test_damaged_checkpoint_is_one_line_and_touches_nothing(unfinished, damage):
    state = unfinished / "checkpoint" / "state.safetensors"
    state.write_bytes(damage(state.read_bytes()))
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert "state.safetensors" in line and "checkpoint" in line
    assert files(unfinished) == before


@pytest.mark.parametrize(
    "edit",
    [
        lambda m: m.update(games_done=str(int(m["games_done"]) - 1)),
        lambda m: m.update(exact_world="False"),
        lambda m: m.update(config_sha256="0" * 64),
        lambda m: m.pop("sha256"),
    ],
    ids=["games_done", "exact_world", "config_sha256", "no-checksum"],
)
def test_checksum_covers_every_metadata_entry(unfinished, edit):
    rewrite_checkpoint(unfinished, edit_meta=edit, rehash=False)
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert "state.safetensors" in line
    assert files(unfinished) == before


def test_no_checksum_with_changed_weights_is_refused(unfinished):
    def change(t):
        t["agent.W"] = t["agent.W"] + 1

    rewrite_checkpoint(unfinished, change, lambda m: m.pop("sha256"), rehash=False)
    before = files(unfinished)
    assert "checksum" in one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert files(unfinished) == before


@pytest.mark.parametrize("text", ["{not json", '{"agent": {"N": -1}}', "[1, 2]", ""])
def test_a_broken_config_json_is_refused(tmp_path, text):
    d = tmp_path / "run"
    d.mkdir()
    (d / "config.json").write_text(text)
    assert "config.json" in one_line(biodream_here("train", "--resume", d))
    assert (d / "config.json").read_text() == text and len(list(d.iterdir())) == 1


@pytest.mark.parametrize("key,value", [("seed", 1), ("model.lr_W", 0.123)])
def test_edited_config_json_is_refused(unfinished, key, value):
    path = unfinished / "config.json"
    cfg = json.loads(path.read_text())
    node = cfg
    for part in key.split(".")[:-1]:
        node = node[part]
    node[key.split(".")[-1]] = value
    path.write_text(json.dumps(cfg, indent=2))
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert "config.json" in line
    assert files(unfinished) == before


def test_a_run_made_before_an_option_existed_still_resumes(unfinished):
    """A version that did not know the options added since (here: the `inputs` section and
    the critic's agent.* fields) wrote a config.json without them and signed its checkpoint
    with that file's hash; this version fills in their defaults and must still resume it."""
    path = unfinished / "config.json"
    cfg = json.loads(path.read_text())
    del cfg["inputs"]
    for k in ("critic", "lr_V", "lam_V"):
        del cfg["agent"][k]
    path.write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    old = {k: v for k, v in cfg.items() if k not in ("device", "checkpoint_every")}
    digest = hashlib.sha256(json.dumps(old, sort_keys=True).encode()).hexdigest()
    rewrite_checkpoint(unfinished, edit_meta=lambda m: m.update(config_sha256=digest))
    p = biodream_here("train", "--resume", unfinished, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert (unfinished / "DONE").exists() and rows(unfinished) == 12 * B


@pytest.mark.parametrize(
    "args,key",
    [
        (["--seed", "3"], "seed"),
        (["--preset", "paper"], "preset"),
        (["--stochastic"], "stochastic"),
        (["--no-awake-learning"], "learn_awake"),
        (["--start-learn", "7"], "start_learn"),
        (["--dtype", "float64"], "dtype"),
        (["--out", "elsewhere"], "out"),
        (["--games", "20"], "games"),
        (["--set", "model.lr_W=0.5"], "model.lr_W"),
        (["--dreams", "3"], "n_dreams"),
    ],
)
def test_resume_refuses_options_that_change_the_run(unfinished, args, key):
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress", *args))
    assert "--resume" in line and key in line
    assert files(unfinished) == before


def test_resume_takes_the_saved_values_and_the_session_options(unfinished):
    p = biodream_here(
        "train", "--resume", unfinished, "--no-progress", "--seed", "0", "--preset", "debug",
        "--games", "12", "--device", "cpu", "--checkpoint-every", "5",
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert run_finished(unfinished)
    assert json.loads((unfinished / "config.json").read_text())["checkpoint_every"] == 3


# --------------------------------------------------------------------------- one writer


def test_a_second_writer_is_refused(unfinished):
    before = files(unfinished)
    with lock_run(unfinished):
        line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
        assert "being written by another biodream process" in line
    assert files(unfinished) == before


def test_two_trainings_at_once(tmp_path):
    """A real second process while the first trains: refused; the first ends intact."""
    d = tmp_path / "run"
    p = start("train", *RUN, "--games", 2000, "--out", d)
    wait_for(p, lambda: rows(d) >= B)
    line = one_line(biodream_here("train", "--resume", d, "--no-progress"))
    assert "being written" in line
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert rows(d) == games_done(d) * B  # the first one's rows only, each once


_HOLDER = """
import fcntl, os, sys, time
os.makedirs(sys.argv[1], exist_ok=True)
fd = os.open(os.path.join(sys.argv[1], sys.argv[2]), os.O_RDWR | os.O_CREAT)
fcntl.flock(fd, fcntl.LOCK_EX)
os.write(fd, f"{os.getpid()}\\n".encode())
print("held", flush=True)
time.sleep(600)
"""


def test_a_second_reproduce_of_one_panel_folder_is_refused(tmp_path):
    """Issue 27: two `reproduce` of one panel folder cannot split its conditions between
    them: while a process holds the panel's lock, a second is refused in one line before
    it writes anything; the lock is free again once its holder is killed."""
    out = tmp_path / "fig2c"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out), ".reproduce.lock"],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        args = ["--preset", "debug", "-B", 1, "--games", 1, "--jobs", 1, "--no-progress"]
        line = one_line(biodream_here("reproduce", "fig2c", *args, "--out", out))
        assert "another `biodream reproduce` is running on this panel folder" in line
        assert f"pid {holder.pid}" in line
        assert [p.name for p in out.iterdir()] == [".reproduce.lock"]  # nothing made
    finally:
        holder.kill()
        holder.wait()
    from biodream.experiments.runner import lock_panel

    with lock_panel(out):  # the kernel freed it with its holder
        assert (out / ".reproduce.lock").read_text() == f"{os.getpid()}\n"


def test_a_second_sweep_of_one_folder_is_refused(tmp_path):
    """Two `sweep` into one --out cannot split its points: while a process holds the
    sweep's lock, a second is refused in one line and trains nothing."""
    out = tmp_path / "sweep"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out), ".sweep.lock"],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        args = ["--preset", "debug", "--games", 1, "--jobs", 1, "--no-progress"]
        line = one_line(biodream_here("sweep", "--grid", "seed=0,1", *args, "--out", out))
        assert "another `biodream sweep` is running on this folder" in line
        assert f"pid {holder.pid}" in line
        assert [p.name for p in out.iterdir()] == [".sweep.lock"]  # nothing trained
    finally:
        holder.kill()
        holder.wait()


def test_two_panels_in_one_folder_take_its_lock_once(tmp_path):
    """Inspection panels may share a folder: one reproduce of both locks it once (a second
    flock of the same file in the same process would refuse the process itself)."""
    from biodream.experiments.registry import PANELS
    from biodream.experiments.runner import run_panels

    out = tmp_path / "inspection"
    both = [(PANELS["fig1d"], out), (PANELS["fig2a"], out)]
    run_panels(both, None, games=2, preset="debug", progress=False)
    assert (out / "fig1d.png").is_file() and (out / "fig2a.png").is_file()


def test_a_planted_panel_lock_link_is_refused(tmp_path):
    out = tmp_path / "fig2c"
    out.mkdir()
    target = tmp_path / "user-file"
    target.write_text("mine\n")
    (out / ".reproduce.lock").symlink_to(target)
    args = ["--preset", "debug", "-B", 1, "--games", 1, "--jobs", 1, "--no-progress"]
    line = one_line(biodream_here("reproduce", "fig2c", *args, "--out", out))
    assert "a link, not a lock file" in line
    assert target.read_text() == "mine\n"
    assert sorted(p.name for p in out.iterdir()) == [".reproduce.lock"]


# --------------------------------------------------------------------------- metrics.csv


def _delete(p: Path) -> None:
    p.unlink()


def _symlink(p: Path) -> None:
    target = p.with_name("elsewhere.csv")
    p.rename(target)
    p.symlink_to(target)


def _binary(p: Path) -> None:
    p.write_bytes(bytes(range(256)) * 8)


def _directory(p: Path) -> None:
    p.unlink()
    p.mkdir()


def _drop_game_0(p: Path) -> None:  # rows the checkpoint covers: refused, not a gap
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:1] + lines[1 + B :]))


@pytest.mark.parametrize("damage", [_delete, _symlink, _binary, _directory, _drop_game_0])
def test_damaged_metrics_csv_is_refused(unfinished, damage):
    damage(unfinished / "metrics.csv")
    before = files(unfinished)
    line = one_line(biodream_here("train", "--resume", unfinished, "--no-progress"))
    assert "metrics.csv" in line
    assert files(unfinished) == before


# --------------------------------------------------------------------------- one line


def test_out_an_existing_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("mine")
    assert "file" in one_line(biodream_here("train", *RUN, "--games", 1, "--out", f))
    assert f.read_text() == "mine"


def test_out_a_name_over_255_characters(tmp_path):
    line = one_line(biodream_here("train", *RUN, "--games", 1, "--out", tmp_path / ("x" * 300)))
    assert "too long" in line.lower()


def test_out_a_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):
        pytest.skip("this user writes into read-only folders (root)")
    line = one_line(biodream_here("train", *RUN, "--games", 1, "--out", ro / "run"), code=1)
    assert "ermission" in line


def test_disk_full_is_one_line_and_keeps_what_was_written(tmp_path):
    """``ulimit -f``: a write past the limit fails (EFBIG); exit 1, one line; the run
    resumes from its last checkpoint once there is room."""
    d = tmp_path / "run"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000))  # < a checkpoint

    p = biodream("train", *RUN, "--games", 12, "--out", d, preexec_fn=limit)
    assert "too large" in one_line(p, code=1).lower()
    assert biodream_here("train", "--resume", d, "--no-progress").returncode == 0
    assert run_finished(d) and rows(d) == 12 * B


def test_networks_too_large_for_memory(tmp_path):
    out = tmp_path / "x"
    line = one_line(
        biodream_here("train", *RUN, "--games", 1, "--set", "model.N=100000", "--out", out)
    )
    assert "GiB" in line and not out.exists()


def test_config_json_a_directory(tmp_path):
    d = tmp_path / "run"
    (d / "config.json").mkdir(parents=True)
    assert "config.json" in one_line(biodream_here("train", "--resume", d, "--no-progress"))


def test_games_0_and_record_beyond_the_run_are_refused_up_front(tmp_path):
    out = tmp_path / "x"
    assert "games" in one_line(biodream_here("train", *RUN, "--games", 0, "--out", out))
    line = one_line(biodream_here("train", *RUN, "--games", 3, "--record", "999", "--out", out))
    assert "999" in line and not out.exists()


def test_a_hand_made_done_is_not_believed(unfinished):
    (unfinished / "DONE").write_text("")
    (unfinished / "weights.safetensors").write_bytes(b"")
    assert not run_finished(unfinished)
    p = biodream_here("train", "--resume", unfinished, "--no-progress")
    assert p.returncode == 0, p.stderr
    assert run_finished(unfinished) and rows(unfinished) == 12 * B


def test_encoder_with_no_held_out_frame_is_refused(tmp_path):
    out = tmp_path / "enc"
    line = one_line(biodream_here("encoder", "train", "--frames", 1, "--out", out))
    assert "frames" in line and not out.exists()


def test_double_ctrl_c_prints_no_traceback(tmp_path):
    d = tmp_path / "run"
    p = start("train", *RUN, "--games", 40, "--out", d)
    wait_for(p, lambda: rows(d) >= B)
    for _ in range(3):
        p.send_signal(signal.SIGINT)
        time.sleep(0.05)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "Traceback" not in err, err


# --------------------------------------------------------------------------- figure, dream


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """Fig 1D's folder with its one condition trained (records of its last game)."""
    out = tmp_path_factory.mktemp("fig1d")
    p = biodream("reproduce", "fig1d", "--preset", "debug", "-B", 1, "--games", 3, "--out", out)
    assert p.returncode == 0, p.stderr
    return out


def test_figure_on_a_truncated_record(tmp_path, recorded):
    out = tmp_path / "fig"
    shutil.copytree(recorded, out)
    for npz in out.rglob("records/*.npz"):
        npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    assert "record" in one_line(biodream_here("figure", "fig1d", out))


def test_figure_on_a_non_numeric_metrics_row(tmp_path, stopped):
    out = tmp_path / "fig2c"
    for cond in ("no-dreaming", "dreaming"):
        shutil.copytree(stopped, out / cond)
    m = out / "dreaming" / "metrics.csv"
    lines = m.read_text().splitlines(keepends=True)
    cells = lines[1].split(",")
    cells[4] = "lots"  # the reward
    lines[1] = ",".join(cells)
    m.write_text("".join(lines))
    line = one_line(biodream_here("figure", "fig2c", out))
    assert "lots" in line and "not a number" in line


def test_dream_on_weights_missing_a_tensor(tmp_path, unfinished):
    w = unfinished / "weights.safetensors"
    t = load_file(str(unfinished / "checkpoint" / "state.safetensors"))
    save_file({k: v for k, v in t.items() if k != "agent.W"}, str(w))
    assert "agent.W" in one_line(biodream_here("dream", unfinished, "--out", tmp_path / "dr"))


# --------------------------------------------------------------------------- reproduce


def _descendants_below(pid: int) -> set[int]:
    """Descendants of ``pid``'s children (not the children themselves)."""
    kids = {int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()}
    return set().union(*(_descendants(k) for k in kids)) if kids else set()


def _descendants(pid: int) -> set[int]:
    parent = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = {c for c, pp in parent.items() if pp == p}
        todo += list(kids - out)
        out |= kids
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def _reproduce(out: Path) -> subprocess.Popen:
    args = ["reproduce", "fig2c", "--preset", "debug", "-B", 1, "--games", 2000]
    return start(*args, "--jobs", 2, "--no-reuse", "--no-progress", "--out", out)


def _training(out: Path) -> list[Path]:
    return [out / "no-dreaming", out / "dreaming"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux")
def test_reproduce_killed_leaves_no_worker_training(tmp_path):
    out = tmp_path / "fig2c"
    p = _reproduce(out)
    wait_for(p, lambda: all(rows(d) >= 1 for d in _training(out)))
    workers = _descendants(p.pid)
    assert len(workers) >= 2
    p.kill()
    p.wait(timeout=30)
    t0 = time.monotonic()
    while _alive(workers) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not _alive(workers), "workers outlived their parent"
    n = [rows(d) for d in _training(out)]
    time.sleep(0.5)
    assert [rows(d) for d in _training(out)] == n
    for d in _training(out):  # and nobody holds their locks
        with lock_run(d):
            pass


def _marked(mark: str) -> set[int]:
    """Live processes (not zombies) whose environment holds ``mark``."""
    found = set()
    for env in Path("/proc").glob("[0-9]*/environ"):
        try:
            if mark.encode() in env.read_bytes():
                found.add(int(env.parent.name))
        except OSError:
            continue
    return _alive(found)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_reproduce_killed_during_start_up_leaves_no_process(tmp_path):
    """Issue 27: ``kill -9`` of ``reproduce`` while its workers start (before they import
    torch: seconds on a loaded machine) leaves no worker and no forkserver a few seconds
    later (each one used to live until its start-up ended, up to 10 s under load)."""
    mark = f"biodream-test-{os.getpid()}-{time.monotonic_ns()}"
    out = tmp_path / "fig2c"
    args = ["reproduce", "fig2c", "--preset", "debug", "-B", 1, "--games", 2000, "--jobs", 2]
    p = subprocess.Popen(
        [*BIODREAM, *map(str, args), "--no-reuse", "--no-progress", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=dict(ENV, BIODREAM_TEST_MARK=mark),
    )
    wait_for(p, lambda: bool(_descendants_below(p.pid)))  # a worker forked, starting up
    assert p.poll() is None
    p.kill()
    p.wait(timeout=30)
    t0 = time.monotonic()
    while _marked(mark) and time.monotonic() - t0 < 3:
        time.sleep(0.05)
    assert not _marked(mark), "processes of reproduce outlived it by 3 s"
    assert all(rows(d) <= 0 for d in _training(out))  # killed before any game


def test_reproduce_sigterm_stops_workers_after_their_game(tmp_path):
    out = tmp_path / "fig2c"
    p = _reproduce(out)
    wait_for(p, lambda: all(rows(d) >= 2 for d in _training(out)))
    workers = _descendants(p.pid)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    t0 = time.monotonic()  # the pool's helpers (forkserver, resource tracker) end after it
    while _alive(workers) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not _alive(workers)
    for d in _training(out):  # each stopped after its game, with a checkpoint
        assert games_done(d) >= 1 and rows(d) == games_done(d)
        assert not (d / "DONE").exists()


def test_reproduce_stops_when_a_worker_is_stopped_from_outside(tmp_path):
    """A SIGTERM sent to one worker only (a scheduler, `kill`): the parent stops the others
    too, each ends after its game with a checkpoint, and the parent says interrupted (exit
    130), draws nothing, marks nothing."""
    out = tmp_path / "fig2c"
    p = _reproduce(out)
    wait_for(p, lambda: all(rows(d) >= 2 for d in _training(out)))
    helpers = _descendants(p.pid) - _descendants_below(p.pid)
    workers = _descendants(p.pid) - helpers  # the forkserver's children: the trainings
    assert len(workers) >= 2
    os.kill(min(workers), signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert not (out / "stats.txt").exists()
    for d in _training(out):
        assert games_done(d) >= 1 and rows(d) == games_done(d)
        assert not (d / "DONE").exists()


# --------------------------------------------------------------------------- reuse copy


def test_an_interrupted_reuse_copy_leaves_nothing_half_made(tmp_path, cartpole):
    root = tmp_path / "runs"
    src = root / "fig2c" / "dreaming"
    shutil.copytree(cartpole, src)
    dst = root / "fig3d" / "dreaming"
    dst.parent.mkdir()
    dead = 4_194_304  # a pid no process has (above Linux's largest pid_max)
    assert not Path(f"/proc/{dead}").exists()
    half = dst.with_name(f".dreaming.copy-{dead}")
    shutil.copytree(cartpole, half, ignore=shutil.ignore_patterns("weights*", "metrics*"))
    # the kill came mid-copy: the leftover is never taken for a finished run
    assert set(finished_runs(root).values()) == {src}
    assert not dst.exists()
    copy_run(src, dst)  # the rerun
    assert run_finished(dst) and not half.exists()
    assert (dst / "REUSED").read_text().startswith("copied from")
    assert (dst / "metrics.csv").read_bytes() == (src / "metrics.csv").read_bytes()
    assert not list(dst.parent.glob(".dreaming.*"))


def test_reuse_copy_replaces_an_unfinished_run_whole(tmp_path, cartpole, stopped):
    src = tmp_path / "src"
    shutil.copytree(cartpole, src)
    dst = tmp_path / "dst"
    shutil.copytree(stopped, dst)
    (dst / "stray").write_text("from the unfinished run")
    copy_run(src, dst)
    assert run_finished(dst) and not (dst / "stray").exists()
    assert np.array_equal(
        load_file(str(dst / "weights.safetensors"))["agent.W"].numpy(),
        load_file(str(src / "weights.safetensors"))["agent.W"].numpy(),
    )


@pytest.mark.parametrize("kind", ["file", "folder", "run"])
def test_a_reuse_copy_copies_no_link(tmp_path, cartpole, capsys, kind):
    """Issue 27: a finished run of another panel that holds a link (to a file, to a folder,
    or is itself one) is never copied, nor are its links: ``copy_run`` refuses it in one
    line before making anything, and ``reproduce``'s reuse says so and trains instead."""
    root = tmp_path / "runs"
    src = root / "fig2c" / "dreaming"
    target = tmp_path / "user"
    if kind == "run":
        elsewhere = tmp_path / "elsewhere"
        shutil.copytree(cartpole, elsewhere)
        src.parent.mkdir(parents=True)
        src.symlink_to(elsewhere, target_is_directory=True)
        bad = src
    else:
        shutil.copytree(cartpole, src)
        if kind == "file":
            target.write_text("mine\n")
            bad = src / "notes.txt"
            bad.symlink_to(target)
        else:
            target.mkdir()
            (target / "x").write_text("mine\n")
            bad = src / "records" / "more"
            bad.parent.mkdir(exist_ok=True)
            bad.symlink_to(target, target_is_directory=True)
    assert set(finished_runs(root).values()) == {src}  # a finished run, links aside
    dst = root / "fig3d" / "dreaming"
    dst.parent.mkdir()
    with pytest.raises(RunError, match="not a regular file or folder") as err:
        copy_run(src, dst)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)
    assert list(dst.parent.iterdir()) == []  # nothing made, no hidden leftover
    cfg = load_config(str(src / "config.json"))
    reuse_finished({"dreaming": cfg}, {"dreaming": dst}, finished_runs(root), progress=True)
    note = capsys.readouterr().err
    assert "not copied, trained here" in note and str(bad) in note
    assert list(dst.parent.iterdir()) == []

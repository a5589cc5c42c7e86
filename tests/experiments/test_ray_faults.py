"""``biodream reproduce --backend ray --address HOST:PORT`` on a Ray cluster that loses a
worker, or its driver: the panel still finishes, with the numbers of an uninterrupted run.

The cluster is one of the tests' own (``ray start --head --block`` with two CPUs, its own
ports and a short temp dir, in a process group of its own that is killed at the end);
every process is found through its parent chain from that cluster, never by name.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import secrets
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from conftest import BIODREAM
from conftest import ENV as BASE_ENV

from biodream.experiments.parallel import wait_unlocked
from biodream.run.directory import LOCK, checkpoint_games, lock_run, run_finished

RAY = Path(sys.executable).with_name("ray")
B = 2
GAMES = 40
EVERY = 2
CONDITIONS = ("no-dreaming", "dreaming")
PANEL = ["reproduce", "fig2c", "--preset", "debug", "-B", str(B), "--games", str(GAMES)]
PANEL += ["--jobs", "2", "--no-progress", "--set", f"checkpoint_every={EVERY}"]
ENV = dict(BASE_ENV, RAY_AUTH_TOKEN=secrets.token_hex(32))
"""Ray 2.61 clusters authenticate by token (RAY_AUTH_MODE=token by default): one of these
tests' own, shared by the cluster and the driver."""
WAIT = 120.0
"""Seconds any one wait of these tests may last (a run of the panel included)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(what: str, ready: Callable[[], object], timeout: float = WAIT, poll=0.05):
    """``ready()``'s first true value, polled; fails after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = ready()
        if value:
            return value
        time.sleep(poll)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


def kill(p: subprocess.Popen) -> None:
    """SIGKILL a process this test started (if still running) and reap it."""
    if p.poll() is None:
        p.kill()
    p.wait(timeout=30)


# --------------------------------------------------------------------------- processes


def parents() -> dict[int, int]:
    """pid -> parent pid of every process (``/proc/<pid>/stat``)."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            out[int(entry)] = int(stat.rpartition(")")[2].split()[1])
    return out


def descendants(root: int) -> list[int]:
    """The processes whose parent chain leads to ``root``."""
    children: dict[int, list[int]] = {}
    for pid, ppid in parents().items():
        children.setdefault(ppid, []).append(pid)
    found, todo = [], [root]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def title(pid: int) -> str:
    """A process's title (Ray's workers rewrite it: ``ray::train_from_json``, ``ray::IDLE``)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()
    except OSError:
        return ""


def held_run(pid: int) -> Path | None:
    """The run directory whose ``.lock`` process ``pid`` holds open (the one it trains)."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return None
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.endswith("/" + LOCK):
            return Path(target).parent
    return None


def free(run: Path) -> bool:
    """No process holds ``run/.lock`` (:func:`biodream.experiments.parallel.wait_unlocked`, not
    waiting).
    Asked of the lock itself: a dying worker's open files can outlive what /proc shows of
    it."""
    return wait_unlocked(run, 0)


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


IN_OPEN = 0x20
"""inotify event (sys/inotify.h): the file was opened."""


class OpenWatch:
    """Hears when any process opens ``path`` (inotify), from the watch's start on."""

    def __init__(self, path: Path) -> None:
        self.libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self.libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        if self.fd < 0 or self.libc.inotify_add_watch(self.fd, bytes(path), IN_OPEN) < 0:
            raise OSError(ctypes.get_errno(), f"inotify on {path}")

    def wait(self, what: str, timeout: float = WAIT) -> None:
        if not select.select([self.fd], [], [], timeout)[0]:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")

    def close(self) -> None:
        os.close(self.fd)


class Cluster:
    """A Ray head of this test module's own: two CPUs on 127.0.0.1, free ports."""

    def __init__(self) -> None:
        self.temp = tempfile.mkdtemp(prefix="rf", dir="/tmp")  # Ray's socket paths: short
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        ports = ["--ray-client-server-port", "--dashboard-port", "--dashboard-agent-grpc-port"]
        ports += ["--dashboard-agent-listen-port", "--metrics-export-port"]
        ports += ["--runtime-env-agent-port", "--node-manager-port", "--object-manager-port"]
        cmd = [str(RAY), "start", "--head", "--block", "--num-cpus", "2"]
        cmd += ["--port", str(self.port), "--node-ip-address", "127.0.0.1"]
        cmd += ["--include-dashboard=false", "--disable-usage-stats", "--temp-dir", self.temp]
        for option in ports:
            cmd += [option, str(free_port())]
        self.log = Path(self.temp + ".log")
        with open(self.log, "w") as log:  # its own process group: killed as one at the end
            self.proc = subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, env=ENV, start_new_session=True
            )
        self.seen: set[int] = set()

    def wait_started(self) -> None:
        def started():
            if self.proc.poll() is not None:
                pytest.fail(f"ray start exited {self.proc.returncode}: {self.log.read_text()}")
            return "Ray runtime started" in self.log.read_text()

        wait_for("the Ray cluster to start", started, timeout=90, poll=0.2)

    def processes(self) -> list[int]:
        found = descendants(self.proc.pid)
        self.seen.update(found)
        return found

    def trainers(self) -> dict[int, Path | None]:
        """Worker pid -> the run it trains, of every worker running a training task."""
        return {p: held_run(p) for p in self.processes() if title(p) == "ray::train_from_json"}

    def stop(self) -> None:
        """SIGTERM to ``ray start`` (it stops what it started), then SIGKILL to its process
        group and to every process ever seen below it (a worker that left the group)."""
        self.processes()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for pid in self.seen:
            if alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)
        shutil.rmtree(self.temp, ignore_errors=True)
        self.log.unlink(missing_ok=True)


class Panel:
    """``biodream reproduce fig2c ...`` in the background, its output in files."""

    def __init__(self, out: Path, *backend: str) -> None:
        self.out = out
        out.parent.mkdir(parents=True, exist_ok=True)
        self.err = out.with_name(out.name + ".err")
        with open(out.with_name(out.name + ".log"), "w") as log, open(self.err, "w") as err:
            self.proc = subprocess.Popen(
                [*BIODREAM, *PANEL, "--out", str(out), *backend], stdout=log, stderr=err, env=ENV
            )

    def finish(self, timeout: float = WAIT) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            kill(self.proc)
            pytest.fail(f"{self.out}: still running after {timeout:.0f} s")

    def stderr(self) -> str:
        return self.err.read_text()[-3000:]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Iterator[Panel]:
    """The panel run uninterrupted with the local backend (the Ray backend's numbers, see
    test_parallel.py), started before the cluster so that both start at once."""
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'biodream[ray]')")
    if not sys.platform.startswith("linux"):
        pytest.skip("finds Ray's processes through /proc (Linux)")
    run = Panel(tmp_path_factory.mktemp("faults") / "reference", "--backend", "local")
    try:
        yield run
    finally:
        kill(run.proc)


@pytest.fixture(scope="module")
def cluster(reference) -> Iterator[Cluster]:
    c = Cluster()
    try:
        c.wait_started()
        yield c
    finally:
        c.stop()


def ray_panel(cluster: Cluster, out: Path) -> Panel:
    return Panel(out, "--backend", "ray", "--address", cluster.address)


def same_as_reference(out: Path, reference: Panel) -> None:
    """Every condition finished, with the reference's metrics.csv and weights, byte for byte."""
    assert reference.finish() == 0, reference.stderr()
    for cond in CONDITIONS:
        a, b = out / cond, reference.out / cond
        assert run_finished(a), cond
        assert (a / "metrics.csv").read_bytes() == (b / "metrics.csv").read_bytes(), cond
        assert (a / "weights.safetensors").read_bytes() == (
            b / "weights.safetensors"
        ).read_bytes(), cond
    assert (out / "fig2c.png").exists()


def games_in_metrics(run: Path) -> int:
    """Games of which metrics.csv holds every realization's row (0: no metrics.csv yet)."""
    if not (run / "metrics.csv").exists():
        return 0
    lines = (run / "metrics.csv").read_text().splitlines()[1:]
    return sum(1 for ln in lines if ln.count(",") > 3) // B


def sessions(run: Path) -> list[int]:
    """The game each training session of the run started from (``timing.json``)."""
    import json

    return [c["from_game"] for c in json.loads((run / "timing.json").read_text())["code"]]


def mid_block(run: Path) -> bool:
    """``run`` has a checkpoint of 2 blocks or more, a game played after it, and games left:
    a kill now loses finished games."""
    kept = checkpoint_games(run)
    return 2 * EVERY <= kept < GAMES - EVERY and games_in_metrics(run) > kept


def training_mid_block(cluster: Cluster, panel: Panel) -> tuple[int, Path] | None:
    """A worker training a run of ``panel`` that is :func:`mid_block`. Fails if the panel
    has ended."""
    assert panel.proc.poll() is None, panel.stderr()
    for pid, run in cluster.trainers().items():
        if run is not None and run.parent == panel.out and mid_block(run):
            return pid, run
    return None


# --------------------------------------------------------------------------- the tests


def test_a_run_held_by_another_process_is_waited_for(tmp_path):
    """What a Ray task does first (``parallel.wait_unlocked``): a run whose lock another
    open file holds is waited for, up to the timeout (then False: the training refuses it),
    and is free (True) as soon as that holder lets go; the lock is probed, never kept."""
    run = tmp_path / "run"
    assert wait_unlocked(run, 0)  # no run yet
    run.mkdir()
    fd = os.open(run / LOCK, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    t0 = time.monotonic()
    assert not wait_unlocked(run, 0.3, poll=0.05)
    assert time.monotonic() - t0 >= 0.3
    threading.Timer(0.3, os.close, (fd,)).start()  # the holder ends
    assert wait_unlocked(run, WAIT, poll=0.05)
    assert time.monotonic() - t0 < WAIT / 2
    with lock_run(run):  # free for the training
        pass


def test_worker_loss_resumes_from_the_checkpoint_with_the_same_numbers(
    cluster, reference, tmp_path
):
    """A Ray worker SIGKILLed while it trains a condition, between two checkpoints (after
    its second, with a game played since): Ray runs the task again in another worker,
    which resumes from the run's last checkpoint (a second session in timing.json, from
    that game); the panel exits 0 and each
    condition's metrics.csv and weights equal the uninterrupted run's. The games finished
    after that checkpoint are played twice (printed; at most checkpoint_every, plus the
    one under way at the kill)."""
    out = tmp_path / "worker-loss"
    panel = ray_panel(cluster, out)
    try:
        pid, run = wait_for(
            "a worker between checkpoints", lambda: training_mid_block(cluster, panel)
        )
        os.kill(pid, signal.SIGKILL)
        wait_for(f"worker {pid} to die", lambda: not alive(pid), timeout=10, poll=0.005)
        kept, played = checkpoint_games(run), games_in_metrics(run)
        code = panel.finish()
        assert code == 0, panel.stderr()
    finally:
        kill(panel.proc)
    replayed = played - kept
    print(f"\nworker loss: {run.name} killed at game {played} of {GAMES}, checkpoint at "
          f"{kept}: {replayed} game(s) played twice (plus the one under way)")  # fmt: skip
    assert 0 <= replayed <= EVERY, (played, kept)
    assert sessions(run) == [0, kept], f"not resumed from the checkpoint at game {kept}"
    same_as_reference(out, reference)


def test_driver_loss_then_reproduce_again_finishes_with_the_same_numbers(
    cluster, reference, tmp_path
):
    """The driver (the ``biodream reproduce`` process, only it) SIGKILLed while its tasks
    train, after a checkpoint: Ray ends its tasks (measured, printed), and the same command
    run again at once resumes each condition from its checkpoint and exits 0 with the
    uninterrupted run's numbers. One run is held meanwhile, for a few seconds, by another
    process: what a task of the dead driver that Ray has not ended yet does (a ``ray://``
    client's tasks live on for the reconnect grace period, 30 s; a lost node's until its
    death is noticed); the rerun's task waits for it (``parallel.RAY_LOCK_WAIT``) instead
    of failing the panel with "being written by another biodream process"."""
    out = tmp_path / "driver-loss"
    first = ray_panel(cluster, out)
    try:
        _, held = wait_for(
            "a worker between checkpoints", lambda: training_mid_block(cluster, first)
        )
        first.proc.kill()  # SIGKILL, the driver alone
        first.proc.wait(timeout=30)
        killed = time.monotonic()
    finally:
        kill(first.proc)
    runs = [out / c for c in CONDITIONS]  # ended: their locks are free (probed)
    wait_for("Ray to end the dead driver's tasks", lambda: all(free(r) for r in runs), 60)
    orphan_s = time.monotonic() - killed
    kept = {c: checkpoint_games(out / c) for c in CONDITIONS}
    played = {c: games_in_metrics(out / c) for c in CONDITIONS}
    fd = os.open(held / LOCK, os.O_RDWR)
    watch, again = OpenWatch(held / LOCK), None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a stand-in for a surviving task
        again = ray_panel(cluster, out)
        watch.wait(f"the rerun's task to open {held / LOCK}")
        time.sleep(2)  # it tries the lock (and, before RAY_LOCK_WAIT, failed the panel)
        assert again.proc.poll() is None, f"the rerun ended while a run was held: {again.stderr()}"
        os.close(fd)  # the stand-in ends
        fd = -1
        code = again.finish()
        assert code == 0, again.stderr()
    finally:
        watch.close()
        if fd >= 0:
            os.close(fd)
        if again is not None:
            kill(again.proc)
    replayed = {c: played[c] - kept[c] for c in CONDITIONS}
    print(f"\ndriver loss: Ray ended its tasks {orphan_s:.1f} s after the driver's SIGKILL; "
          f"games in metrics.csv {played}, checkpoint {kept}: played twice {replayed}")  # fmt: skip
    for c in CONDITIONS:
        assert 0 <= replayed[c] <= EVERY, (c, played, kept)
        if 0 < kept[c] < GAMES:  # (one that finished before the kill is not trained again)
            assert sessions(out / c)[-1] == kept[c], c  # resumed from the checkpoint
    same_as_reference(out, reference)


def test_a_plugin_reaches_the_clusters_workers(cluster, tmp_path):
    """``--plugin``: the cluster was started without it (its workers' environment lacks
    BIODREAM_PLUGINS), and the tasks still import the user's variant (``runtime_env``)."""
    plugin = Path(__file__).resolve().parents[2] / "examples" / "my_variant.py"
    out = tmp_path / "sweep"
    p = subprocess.run(
        [*BIODREAM, "--plugin", str(plugin), "sweep", "--backend", "ray", "--address",
         cluster.address, "-j", "2", "--preset", "debug", "-B", "1", "--games", "2",
         "--no-progress", "--grid", "variants.real_baseline.decay=0.5,0.8", "--out", str(out)],
        capture_output=True, text=True, env=ENV, timeout=WAIT,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert all((out / f"variants.real_baseline.decay={d}" / "DONE").exists() for d in (0.5, 0.8))

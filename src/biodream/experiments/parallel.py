"""Where trainings run: in this process, in a local process pool, or as tasks on Ray.

A *task* is one (Config, run directory) pair; :func:`run_tasks` trains every task into its
directory, resuming one that holds an unfinished run. The results are the run directories
themselves, so whichever backend ran them, ``biodream figure`` and ``--resume`` read them
the same way, and the numbers do not depend on the backend: every random draw is keyed
by (seed, realization, game) and each task uses one torch thread.

Backends:

- ``local``: ``jobs`` <= 1 (or one task) trains in this process, one task after the
  other; otherwise a pool of ``jobs`` worker processes (forkserver on Linux).
- ``ray``: one Ray task per run directory (``num_cpus=1``) on the cluster at ``address``
  (``"auto"``: the one this machine belongs to) or on a new local Ray instance with
  ``jobs`` CPUs when ``address`` is None. Every node needs the same biodream installed
  and must see the run directories at the same (absolute) path: a shared filesystem. A
  task whose node dies is retried, and resumes from the run's last checkpoint. A task
  whose run is still held by a task of a dead driver (which Ray may leave running for
  tens of seconds: a ``ray://`` client's, or one whose node was lost) waits for it
  (:data:`RAY_LOCK_WAIT`), so ``reproduce`` run again at once resumes instead of refusing.
"""

from __future__ import annotations

import fcntl
import json
import os
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from biodream.core.config import Config, build_config

BACKENDS = ("local", "ray")

Task = tuple[Config, Path]


class TaskError(RuntimeError):
    """A training task failed, or the backend cannot run (one-line message)."""


def train_one(cfg: Config, out_dir: Path, progress: bool, log_dir: Path | None = None) -> Path:
    """Train one task; a directory that already holds its config is resumed. ``log_dir``:
    also write its metrics as TensorBoard scalars there."""
    from biodream.run.training import train

    resume = (Path(out_dir) / "config.json").exists()
    if log_dir is None:
        return train(cfg, out_dir, progress=progress, resume=resume)
    from biodream.interop.tensorboard import TensorBoardLogger

    logger = TensorBoardLogger(log_dir, cfg, out_dir)
    try:
        return train(cfg, out_dir, progress=progress, resume=resume, on_rows=logger)
    finally:
        logger.close()


def log_dirs(tasks: Sequence[Task], tensorboard: Path | None) -> list[Path | None]:
    """Each task's TensorBoard folder: its run directory's path below the folder common to
    all tasks (``fig2c/dreaming``, ``fig2c/dreaming/part0``, ...), under ``tensorboard``."""
    if tensorboard is None:
        return [None] * len(tasks)
    dirs = [Path(d).resolve() for _, d in tasks]
    root = Path(os.path.commonpath(dirs)) if len(dirs) > 1 else dirs[0].parent
    root = root.parent if root in dirs else root
    return [Path(tensorboard) / d.relative_to(root) for d in dirs]


def one_thread() -> None:
    """One torch (and BLAS) thread in this worker: tasks share the machine's cores."""
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set, or parallel work already started in this process
        pass


_STOPPED = {"now": False}
"""Set in a worker once SIGINT/SIGTERM stopped it: it starts no further task."""


def _stop_worker(signum, frame) -> None:
    _STOPPED["now"] = True


def local_worker(parent: int) -> None:
    """Initializer of a local pool worker: killed (SIGKILL, which its run survives: it
    resumes from its checkpoint) as soon as the process ``parent`` that runs the pool is
    gone, so no training outlives a killed ``reproduce``; then one thread; in a process
    group of its own (a Ctrl-C reaches the parent only, which sends each worker one
    SIGTERM); a SIGTERM between tasks, or during one (which stops after its game, with a
    checkpoint), ends its work.

    The watch starts first, before torch is imported (seconds on a loaded machine, during
    which a killed parent used to leave its workers running): a thread waiting on the
    parent's pidfd, and on Linux ``PR_SET_PDEATHSIG`` too (the kernel kills the worker when
    its own parent, the forkserver, ends: the forkserver ends with the pool's process)."""
    _set_parent_death_signal()
    threading.Thread(target=_die_with, args=(parent,), daemon=True).start()
    os.setpgid(0, 0)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop_worker)
    one_thread()


PR_SET_PDEATHSIG = 1
"""``prctl`` option (linux/prctl.h): the signal this process gets when its parent ends."""


def _set_parent_death_signal() -> None:
    """SIGKILL this process when its parent process ends (Linux; elsewhere nothing)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError, TypeError):  # no libc prctl: the pidfd watch remains
        pass


def _die_with(pid: int) -> None:
    """Block until process ``pid`` ends (a pidfd where Linux has one), then SIGKILL self."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        fd = -1
    except (AttributeError, OSError):  # no pidfd here: poll
        fd = None
    if fd is None:
        while process_alive(pid):
            time.sleep(0.5)
    elif fd >= 0:
        select.select([fd], [], [])
    os.kill(os.getpid(), signal.SIGKILL)


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (a zombie counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


RAY_LOCK_WAIT = 120.0
"""Seconds a Ray task waits for its run directory's lock (:func:`biodream.run.directory.lock_run`)
held by another process, before its training refuses in one line: what Ray may take to end
the tasks of a driver that died (a ``ray://`` client's reconnect grace period is 30 s; a
lost node's tasks, until its death is noticed), which would otherwise make ``reproduce``
run again at once fail on the very runs it resumes."""


def wait_unlocked(run_dir: Path, timeout: float, poll: float = 0.5) -> bool:
    """Wait until no process holds ``run_dir/.lock``, for at most ``timeout`` seconds;
    whether it is free (a run without a lock file is). The lock is only probed, never kept:
    the training takes it itself."""
    from biodream.run.directory import LOCK

    deadline = time.monotonic() + timeout
    while True:
        try:
            fd = os.open(Path(run_dir) / LOCK, os.O_RDWR | os.O_NOFOLLOW)
        except FileNotFoundError:
            return True
        except OSError:  # a link, not ours to read: lock_run refuses it in one line
            return True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            pass
        except OSError:  # a filesystem without flock: lock_run says so
            return True
        finally:
            os.close(fd)  # frees the probe's lock, if it got it
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll)


def train_from_json(
    cfg_json: str, out_dir: str, log_dir: str | None = None, lock_wait: float = 0.0
) -> str:
    """What a worker process or a Ray task runs: JSON in, the run directory out.
    ``lock_wait``: seconds to wait for a run held by another process (:func:`wait_unlocked`)
    before training (which refuses a run still held)."""
    if _STOPPED["now"]:
        raise KeyboardInterrupt
    if lock_wait > 0:
        wait_unlocked(Path(out_dir), lock_wait)
    one_thread()
    cfg = build_config(json.loads(cfg_json))
    logs = Path(log_dir) if log_dir else None
    try:
        return str(train_one(cfg, Path(out_dir), progress=False, log_dir=logs))
    except KeyboardInterrupt:
        _STOPPED["now"] = True
        raise


def _one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def run_tasks(
    tasks: Sequence[Task],
    jobs: int = 1,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    tensorboard: Path | None = None,
    on_done: Callable[[Path], None] | None = None,
) -> None:
    """Train every task into its directory with ``backend``; the first failure stops
    the others (their last checkpoints are kept) and raises :class:`TaskError`.
    ``tensorboard``: each task also logs its metrics there (:func:`log_dirs`).
    ``on_done``: called with each task's directory as soon as it has finished."""
    tasks = [(cfg, Path(d)) for cfg, d in tasks]
    logs = log_dirs(tasks, tensorboard)
    finished = on_done or (lambda d: None)
    if backend == "local":
        _run_local(tasks, jobs, progress, logs, finished)
    elif backend == "ray":
        _run_ray(tasks, jobs, progress, address, logs, finished)
    else:
        raise TaskError(f"unknown backend {backend!r} (valid: {', '.join(BACKENDS)})")


# --------------------------------------------------------------------------- local


def _signal_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM to every worker of ``pool``: each finishes its game, checkpoints and stops."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        try:
            os.kill(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass


def _run_local(
    tasks: list[Task], jobs: int, progress: bool, logs: list, finished: Callable[[Path], None]
) -> None:
    if jobs <= 1 or len(tasks) <= 1:
        for (cfg, d), log in zip(tasks, logs, strict=True):
            train_one(cfg, d, progress, log)
            finished(d)
        return
    ctx = get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
    if ctx.get_start_method() == "forkserver":
        # the forkserver imports this module once, so a worker forked from it starts
        # watching its parent at once, instead of after importing biodream (see local_worker)
        ctx.set_forkserver_preload(["__main__", __name__])
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(tasks)),
        mp_context=ctx,
        initializer=local_worker,
        initargs=(os.getpid(),),
    )
    stop: list[int] = []

    def _stop(signum, frame):  # Ctrl-C / SIGTERM: each worker ends after its game
        stop.append(signum)
        if len(stop) > 1:
            raise KeyboardInterrupt  # a second one: at once (the workers die with us)
        _signal_workers(pool)

    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        futures = {
            pool.submit(train_from_json, cfg.to_json(), str(d), log and str(log)): d
            for (cfg, d), log in zip(tasks, logs, strict=True)
        }
        remaining = set(futures)
        interrupted = False  # a worker stopped by a signal of its own (a scheduler, kill)
        while remaining:
            done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for f in done:
                if f.cancelled():
                    continue
                err = f.exception()
                if stop or isinstance(err, KeyboardInterrupt):
                    if isinstance(err, KeyboardInterrupt) and not interrupted and not stop:
                        interrupted = True  # the others end after their game, too
                        _signal_workers(pool)
                    for g in remaining:
                        g.cancel()
                    continue
                if err is not None:
                    for g in remaining:
                        g.cancel()
                    raise TaskError(f"training {futures[f]} failed: {_one_line(err)}") from err
                if progress:
                    print(f"done: {futures[f]}", flush=True)
                finished(futures[f])
        if stop or interrupted:  # not done: no figure from unfinished runs
            raise KeyboardInterrupt
    finally:
        pool.shutdown(wait=len(stop) < 2, cancel_futures=True)
        for sig, handler in old.items():
            signal.signal(sig, handler)


# --------------------------------------------------------------------------- ray


def import_ray() -> Any:
    """The ``ray`` module, or a one-line :class:`TaskError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise TaskError("Ray is not installed: pip install 'biodream[ray]'") from None
    return ray


def connect_ray(address: str | None = None, jobs: int | None = None) -> Any:
    """Connect to the Ray cluster at ``address`` (``"auto"``, ``"ray://host:10001"``,
    ``"host:6379"``), or start a local instance with ``jobs`` CPUs when it is None.
    Connecting again is a no-op; returns the ``ray`` module."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
    from biodream.variants import PLUGINS_ENV

    if os.environ.get(PLUGINS_ENV):  # --plugin: the user's variants, in every task too
        kwargs["runtime_env"] = {"env_vars": {PLUGINS_ENV: os.environ[PLUGINS_ENV]}}
    if address is None and not os.environ.get("RAY_ADDRESS"):
        # a new instance of our own, even where `ray start` runs on this machine
        address = "local"
        kwargs.update(num_cpus=jobs, include_dashboard=False)
    elif address:
        _probe(address)
    try:
        ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as err:
        where = "a local Ray instance" if address == "local" else address or "RAY_ADDRESS"
        raise TaskError(f"cannot connect to Ray at {where}: {_one_line(err)}") from None
    return ray


def _probe(address: str, timeout: float = 5.0) -> None:
    """Fail fast (Ray itself retries for minutes) when ``host:port`` does not answer."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        return  # "auto", "local" or a form Ray parses itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise TaskError(
            f"cannot reach the Ray cluster at {address} ({_one_line(err)}); "
            "is `ray start --head` running there?"
        ) from None


def ray_cpus(address: str | None = None) -> int:
    """CPUs of the Ray cluster at ``address`` (connecting to it): a default for ``--jobs``."""
    ray = connect_ray(address)
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _run_ray(
    tasks: list[Task],
    jobs: int,
    progress: bool,
    address: str | None,
    logs: list,
    finished: Callable[[Path], None],
) -> None:
    ray = import_ray()
    if not tasks:
        return
    started_here = not ray.is_initialized()
    connect_ray(address, jobs=max(1, jobs))
    # a task whose worker or node dies is run again, and resumes from its checkpoint;
    # an exception raised by the training itself is not retried. A run still held by a
    # dead driver's task (not ended yet by Ray) is waited for, then resumed.
    remote = ray.remote(num_cpus=1, max_retries=2)(train_from_json)
    refs = {
        remote.remote(
            cfg.to_json(), str(d.resolve()), log and str(Path(log).resolve()), RAY_LOCK_WAIT
        ): d
        for (cfg, d), log in zip(tasks, logs, strict=True)
    }
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    ray.get(ref)
                except Exception as err:  # RayTaskError wraps the worker's exception
                    for r in pending:
                        ray.cancel(r)
                    cause = getattr(err, "cause", None) or err
                    raise TaskError(f"training {refs[ref]} failed: {_one_line(cause)}") from None
                if progress:
                    print(f"done: {refs[ref]}", flush=True)
                finished(refs[ref])
    except KeyboardInterrupt:  # Ctrl-C: cancel them all; each resumes from its checkpoint
        for r in pending:
            ray.cancel(r)
        raise
    finally:
        if started_here:
            ray.shutdown()

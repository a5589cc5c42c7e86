"""Files of a run directory, which is untrusted input: the one way biodream writes and
reads them.

Writes (:func:`write_bytes`, :func:`write_text`, :func:`append_bytes`, :func:`save_figure`,
:func:`write_with`) never follow a link: the temporary is created with
``O_CREAT | O_EXCL | O_NOFOLLOW`` and renamed over the destination (a rename replaces a
planted link, never writes through it); every folder between the directory the user named
(``root``) and the file is checked with ``lstat`` to be a real folder, made if missing
(:func:`ensure_dir`); a destination that is a folder is refused.

Reads (:func:`open_regular`, :func:`read_bytes`, :func:`read_text`) open only regular files
(a FIFO or a device is refused at once, never waited on) and refuse a file larger than
the limit the caller names, before reading it.

Every refusal is a :class:`RunError` with one line.
"""

from __future__ import annotations

import fcntl
import io
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

MiB = 2**20
TEXT_LIMIT = 64 * MiB
"""Largest config/JSON/CSV-like text file read whole (metrics.csv of 10^5 rows is ~15 MiB)."""
TENSOR_LIMIT = 64 * 2**30
"""Largest weights/checkpoint file read."""


class RunError(RuntimeError):
    """A run directory that cannot be used as asked (holds another run, is broken)."""


def _rel_parts(path: Path, root: Path) -> list[str]:
    try:
        rel = Path(os.path.abspath(path)).relative_to(os.path.abspath(root))
    except ValueError:
        raise RunError(f"{path}: outside {root}; refused") from None
    if ".." in rel.parts:
        raise RunError(f"{path}: outside {root}; refused")
    return list(rel.parts)


def ensure_dir(path: Path | str, root: Path | str | None = None) -> Path:
    """Make the folder ``path`` (and the missing ones between ``root`` and it); each one
    below ``root`` must be a real folder, not a link (``root`` itself, the directory the
    user named, may be anything that leads to a folder). Returns ``path``."""
    path = Path(path)
    root = Path(root) if root is not None else path
    if not root.exists():
        root.mkdir(parents=True, exist_ok=True)
    elif not root.is_dir():
        raise RunError(f"{root} is a file, not a folder; choose another")
    cur = root
    for part in _rel_parts(path, root):
        cur = cur / part
        try:
            st = os.lstat(cur)
        except FileNotFoundError:
            try:
                os.mkdir(cur)
            except FileExistsError:
                pass
            st = os.lstat(cur)
        if stat.S_ISLNK(st.st_mode):
            raise RunError(f"{cur}: a link, not a folder; refused (remove it)")
        if not stat.S_ISDIR(st.st_mode):
            raise RunError(f"{cur}: not a folder; refused (remove it)")
    return path


def _check_dest(path: Path) -> None:
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        raise RunError(f"{path}: a folder where a file belongs; refused (remove it)")


def _open_new(tmp: Path) -> int:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(tmp, flags, 0o644)
    except FileExistsError:
        pass
    st = os.lstat(tmp)  # a leftover temporary (or one planted): removed, never written through
    if stat.S_ISDIR(st.st_mode):
        raise RunError(f"{tmp}: a folder where a temporary file belongs; refused (remove it)")
    os.unlink(tmp)
    return os.open(tmp, flags, 0o644)


def write_bytes(path: Path | str, data: bytes, root: Path | str | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (temporary, fsync, rename), following no link;
    the folders between ``root`` (default: ``path``'s folder) and ``path`` are checked
    (and made) by :func:`ensure_dir`. A failed write raises OSError and leaves the old file."""
    path = Path(path)
    ensure_dir(path.parent, root if root is not None else path.parent)
    _check_dest(path)
    tmp = path.with_name(path.name + ".tmp")
    fd = _open_new(tmp)  # a temporary left by a failed write is replaced by the next one
    with os.fdopen(fd, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    _check_dest(path)
    os.replace(tmp, path)
    return path


def write_text(path: Path | str, text: str, root: Path | str | None = None) -> Path:
    return write_bytes(path, text.encode(), root)


def _open_no_link(path: Path, flags: int, what: str) -> int:
    """``os.open(path, flags)`` (flags with O_NOFOLLOW), a link or a folder at ``path``
    refused in one line (``what`` belongs there); any other OSError raised as it is."""
    try:
        return os.open(path, flags, 0o644)
    except OSError as err:
        if os.path.islink(path):
            raise RunError(f"{path}: a link, not a {what}; refused (remove it)") from None
        if os.path.isdir(path):
            folder = f"{path}: a folder where a {what} belongs; refused (remove it)"
            raise RunError(folder) from None
        raise err


def append_bytes(path: Path | str, data: bytes, root: Path | str | None = None) -> bool:
    """Append ``data`` to the regular file ``path`` (created if missing, never through a
    link), fsynced. Returns whether the file was new."""
    path = Path(path)
    ensure_dir(path.parent, root if root is not None else path.parent)
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    fd = _open_no_link(path, flags | os.O_NONBLOCK, "regular file")
    with os.fdopen(fd, "ab") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise RunError(f"{path}: not a regular file; refused")
        new = st.st_size == 0
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return new


def save_figure(fig: Any, path: Path | str, root: Path | str | None = None, **kw: Any) -> Path:
    """``fig.savefig`` into memory, then :func:`write_bytes` (format from the suffix)."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", **kw)
    return write_bytes(path, buf.getvalue(), root)


def write_with(
    path: Path | str, writer: Callable[[str], object], root: Path | str | None = None
) -> Path:
    """For a library that only writes to a file name (h5py, PIL): ``writer(name)`` writes
    into a private temporary folder, whose file is then copied with :func:`write_bytes`."""
    tmpdir = tempfile.mkdtemp(prefix="biodream-")
    try:
        name = os.path.join(tmpdir, Path(path).name)
        writer(name)
        with open(name, "rb") as f:
            data = f.read()
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return write_bytes(path, data, root)


@contextmanager
def hold_lock(path: Path | str, busy: str) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the lock file ``path`` (a regular file, created if
    missing, never through a link) while the block runs; the holder's pid is written in
    it. Another process holding it: a :class:`RunError` ``busy`` (with that pid). The
    kernel frees the lock when the holder dies, so a killed process never blocks the next
    one. A lock file this call created is removed when the block ends (still held, and a
    waiter that locked the removed file tries again), so the folder is left as found."""
    path = Path(path)
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    while True:
        created = not os.path.lexists(path)
        fd = _open_no_link(path, flags, "lock file")
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise RunError(f"{path}: not a regular file; refused (remove it)")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
                who = f" (pid {holder})" if holder.isdigit() else ""
                raise RunError(busy + who) from None
        except BaseException:
            os.close(fd)
            raise
        if _same_file(path, fd):
            break
        os.close(fd)  # its holder removed it before we locked it: lock the new one
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        if created and _same_file(path, fd):
            os.unlink(path)  # still held: nobody else locks this file from now on
        os.close(fd)  # closing gives the lock back


def _same_file(path: Path, fd: int) -> bool:
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


@contextmanager
def locked_folder(folder: Path | str, lock_name: str, busy: str) -> Iterator[Path]:
    """Make ``folder`` (and the missing folders above it) and hold its lock file
    ``lock_name`` (:func:`hold_lock`) while the block runs. If the block raises (a
    refusal), the folders this call made are removed again where they are still empty, so
    a refused command leaves the disk as it found it; what a run wrote is never removed."""
    folder = Path(folder)
    made, cur = [], Path(os.path.abspath(folder))
    while not os.path.lexists(cur):
        made.append(cur)
        cur = cur.parent
    ensure_dir(folder)
    try:
        with hold_lock(folder / lock_name, busy):
            yield folder
    except BaseException:
        for d in made:  # the innermost first
            try:
                os.rmdir(d)
            except OSError:
                break  # not empty: what is in it stays
        raise


# ----------------------------------------------------------------------------- reads


def is_regular(path: Path | str) -> bool:
    """Whether ``path`` is (or links to) a regular file; a FIFO, device or folder is not."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def open_regular(path: Path | str, limit: int | None = TEXT_LIMIT) -> IO[bytes]:
    """Open ``path`` for reading in binary, only if it is a regular file (never blocks on a
    FIFO) of at most ``limit`` bytes (None: any size)."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except IsADirectoryError:
        raise RunError(f"{path}: a folder, not a file") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise RunError(f"{path}: not a regular file (a FIFO, device or socket); refused")
        if limit is not None and st.st_size > limit:
            raise RunError(
                f"{path}: {st.st_size / MiB:.0f} MiB, more than the {limit / MiB:.0f} MiB "
                "limit for this file; refused"
            )
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_bytes(path: Path | str, limit: int | None = TEXT_LIMIT) -> bytes:
    with open_regular(path, limit) as f:
        return f.read()


def read_text(path: Path | str, limit: int | None = TEXT_LIMIT) -> str:
    """The text of a regular file of at most ``limit`` bytes; not UTF-8 is a RunError."""
    data = read_bytes(path, limit)
    try:
        return data.decode()
    except UnicodeDecodeError as err:
        raise RunError(f"{path}: not a text file ({err})") from None


DEFLATE_RATIO = 1100
"""Deflate cannot expand a byte into more than 1032: a zip member that says otherwise lies."""


def memory_limit() -> int:
    """Half this machine's memory: the most one file read from a run directory may make
    biodream allocate (64 GiB where the machine's memory is unknown)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):
        return 64 * 2**30


RECORD_MEMBER_LIMIT = 256 * MiB
"""Largest array of a record read: a recorded game's frames at Boxing's longest
(about 1,800 steps of 210 x 160 x 3 bytes) are 181 MiB."""


def load_npz(
    path: Path | str, limit: int | None = None, member_limit: int = RECORD_MEMBER_LIMIT
) -> dict[str, Any]:
    """The arrays of an npz record, checked before anything is allocated: a regular file;
    every member a numeric ``.npy`` of at most ``member_limit`` bytes whose header's size
    fits the member (and the member what its compressed bytes can hold); all of them
    together at most ``limit`` bytes (default :func:`memory_limit`). A damaged or
    oversized file is a :class:`RunError` naming it and the limit."""
    import zipfile
    import zlib

    import numpy as np

    limit = memory_limit() if limit is None else limit
    out: dict[str, Any] = {}
    total = 0
    try:
        with open_regular(path, None) as fh, zipfile.ZipFile(fh) as z:
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    raise RunError(f"{path}: member {info.filename!r} is not an array")
                if info.file_size > max(info.compress_size, 1) * DEFLATE_RATIO + 4096:
                    raise RunError(f"{path}: member {info.filename!r} claims an impossible size")
                if info.file_size > member_limit + 4096:  # the array and its header
                    raise RunError(
                        f"{path}: member {info.filename!r} of {info.file_size / MiB:.0f} MiB, "
                        f"more than the {member_limit / MiB:.0f} MiB limit for one array; refused"
                    )
                with z.open(info) as m:
                    version = np.lib.format.read_magic(m)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(m)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(m)
                    if dtype.hasobject:
                        raise RunError(f"{path}: member {info.filename!r} holds objects")
                    nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
                    total += nbytes
                    if nbytes > info.file_size or nbytes > member_limit or total > limit:
                        raise RunError(
                            f"{path}: arrays of {total / MiB:.0f} MiB, more than the member "
                            f"holds or the {limit / MiB:.0f} MiB limit; refused"
                        )
            for info in z.infolist():
                with z.open(info) as m:
                    out[info.filename[: -len(".npy")]] = np.lib.format.read_array(
                        m, allow_pickle=False
                    )
    except RunError:
        raise
    except IsADirectoryError:
        raise RunError(f"{path}: a folder, not a record") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise RunError(f"{path}: damaged record ({msg})") from None
    return out

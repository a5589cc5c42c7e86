"""The development lock (requirements/dev.lock) and pyproject.toml agree, and this
environment is the lock's."""

from __future__ import annotations

import importlib.util
import re
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("lock", ROOT / "tools" / "lock.py")
assert spec is not None and spec.loader is not None
lock = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lock)


def test_lock_matches_pyproject():
    assert lock.disagreements() == []


def _copy(tmp_path: Path, pyproject: str | None = None, lock_text: str | None = None):
    p, q = tmp_path / "pyproject.toml", tmp_path / "dev.lock"
    p.write_text(pyproject or (ROOT / "pyproject.toml").read_text())
    q.write_text(lock_text or lock.LOCK.read_text())
    return p, q


def test_a_dependency_missing_from_the_lock_is_found(tmp_path):
    text = (
        (ROOT / "pyproject.toml")
        .read_text()
        .replace('"uv>=0.13.15",', '"uv>=0.13.15", "a-package-nobody-locked>=1",')
    )
    p, q = _copy(tmp_path, pyproject=text)
    problems = lock.disagreements(p, q)
    assert any("other dependencies" in s for s in problems)
    assert "a-package-nobody-locked: in pyproject.toml, not in the lock" in problems


def test_a_package_dropped_from_the_lock_or_out_of_range_is_found(tmp_path):
    body = lock.LOCK.read_text()
    dropped = re.sub(r"^scipy==[^\n]*\n(    --hash[^\n]*\n)*", "", body, flags=re.M)
    assert dropped != body
    p, q = _copy(tmp_path, lock_text=dropped)
    assert any(s.startswith("scipy: in pyproject.toml") for s in lock.disagreements(p, q))
    old = re.sub(r"^tqdm==[0-9.]+", "tqdm==4.0.0", body, flags=re.M)
    p, q = _copy(tmp_path, lock_text=old)
    assert any(s.startswith("tqdm: the lock pins ['4.0.0']") for s in lock.disagreements(p, q))


def test_a_package_no_dependency_needs_is_found(tmp_path):
    stray = (
        lock.LOCK.read_text() + "left-over-package==1.0 \\\n    --hash=sha256:" + "0" * 64 + "\n"
    )
    p, q = _copy(tmp_path, lock_text=stray)
    assert lock.disagreements(p, q) == ["left-over-package: in the lock, needed by no dependency"]


@pytest.mark.parametrize("name", sorted(lock.locked_packages()))
def test_installed_as_locked(name):
    """Each locked package installed here has a version the lock pins (CI installs from it)."""
    try:
        installed = metadata.version(name)
    except metadata.PackageNotFoundError:
        pytest.skip(f"{name}: not for this platform or Python (a marker of the lock)")
    assert installed in lock.locked_packages()[name]


def test_torch_is_the_makefiles():
    wanted = re.search(r"^TORCH\s*:=\s*(\S+)", (ROOT / "Makefile").read_text(), re.M)
    assert wanted is not None
    assert metadata.version("torch").split("+")[0] == wanted.group(1)

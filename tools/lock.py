"""Write the development lock, ``requirements/dev.lock``, from pyproject.toml (``make lock``).

    python tools/lock.py            # resolve again and write the lock
    python tools/lock.py --check    # exit 1 where pyproject.toml and the lock disagree

The lock is what ``make setup`` and CI install: every package of the runtime dependencies
and of the ``dev`` extra, pinned with its hashes (``uv pip compile --universal
--generate-hashes``, for every platform and Python from 3.11). Users who ``pip install
biodream`` keep pyproject.toml's ranges; the lock is for development and CI only.

torch is left out of the lock, and so are the CUDA-only packages it pulls on Linux
(``nvidia-*``, ``cuda-*``, ``triton``): which build of torch 2.13.0 a machine gets (the
CPU wheel where one lies on disk, else the default one) is the machine's choice, so torch
is pinned by version in the Makefile, not by hash. Its pure-Python dependencies (sympy,
filelock, ...) are in the lock.

The lock's header holds the SHA-256 of pyproject.toml's dependency lists, so a change to
them without a new lock fails ``--check`` (and tests/project/test_lock.py).
"""

from __future__ import annotations

import argparse
import hashlib
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements" / "dev.lock"
EXTRA = "dev"
PYTHON_FLOOR = "3.11"
NOT_LOCKED = ("torch",)
"""Pinned by version in the Makefile, not here (its build is the machine's choice)."""
GPU_ONLY = re.compile(r"^(nvidia-|cuda-|triton$)")
"""Packages torch pulls only for its CUDA build."""
HASH_LINE = "# pyproject-dependencies-sha256: "


def dependencies(pyproject: Path = ROOT / "pyproject.toml") -> list[str]:
    """The runtime dependencies and the ``dev`` extra, as written in pyproject.toml."""
    project = tomllib.loads(pyproject.read_text())["project"]
    return [*project["dependencies"], *project["optional-dependencies"][EXTRA]]


def dependencies_sha256(pyproject: Path = ROOT / "pyproject.toml") -> str:
    return hashlib.sha256("\n".join(dependencies(pyproject)).encode()).hexdigest()


def locked_sha256(lock: Path = LOCK) -> str | None:
    for line in lock.read_text().splitlines():
        if line.startswith(HASH_LINE):
            return line[len(HASH_LINE) :].strip()
    return None


def locked_packages(lock: Path = LOCK) -> dict[str, list[str]]:
    """Package name (normalized) → the versions the lock pins (one per marker set)."""
    out: dict[str, list[str]] = {}
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^ ;\\]+)", line)
        if m:
            out.setdefault(normalize(m.group(1)), []).append(m.group(2))
    return out


def disagreements(pyproject: Path = ROOT / "pyproject.toml", lock: Path = LOCK) -> list[str]:
    """Where pyproject.toml and the lock disagree: a dependency the lock lacks (or pins
    outside its range), a locked package no dependency needs (markers ignored, requirements
    read from the installed packages' metadata), or a lock made from other dependencies."""
    from importlib import metadata

    from packaging.requirements import Requirement

    pinned = locked_packages(lock)
    problems = []
    if locked_sha256(lock) != dependencies_sha256(pyproject):
        problems.append("the lock was made from other dependencies: run `make lock`")
    wanted = [Requirement(r) for r in dependencies(pyproject)]
    for req in wanted:
        name = normalize(req.name)
        if name in NOT_LOCKED:
            continue
        versions = pinned.get(name, [])
        if not versions:
            problems.append(f"{req.name}: in pyproject.toml, not in the lock")
        elif not any(req.specifier.contains(v, prereleases=True) for v in versions):
            problems.append(f"{req.name}: the lock pins {versions}, outside {req.specifier}")
    reached, todo = set(), [normalize(r.name) for r in wanted]
    while todo:
        name = todo.pop()
        if name in reached:
            continue
        reached.add(name)
        try:
            requires = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue
        todo += [normalize(Requirement(r).name) for r in requires]
    problems += [f"{n}: in the lock, needed by no dependency" for n in pinned if n not in reached]
    return problems


def normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _compile(no_emit: list[str], out: Path) -> str:
    cmd = [
        sys.executable, "-m", "uv", "pip", "compile", "pyproject.toml", "--extra", EXTRA,
        "--universal", "--python-version", PYTHON_FLOOR, "--generate-hashes", "--quiet",
        "--no-header", "-o", str(out),
    ]  # fmt: skip
    for name in no_emit:
        cmd += ["--no-emit-package", name]
    subprocess.run(cmd, cwd=ROOT, check=True)
    return out.read_text()


def write_lock() -> Path:
    """Resolve twice: once to find the CUDA-only packages, then without them."""
    LOCK.parent.mkdir(exist_ok=True)
    tmp = LOCK.with_suffix(".tmp")
    try:
        first = locked_packages_text(_compile(list(NOT_LOCKED), tmp))
        gpu = sorted(n for n in first if GPU_ONLY.match(n))
        body = _compile([*NOT_LOCKED, *gpu], tmp)
    finally:
        tmp.unlink(missing_ok=True)
    left_out = textwrap.wrap(", ".join(gpu) or "none", 86, break_on_hyphens=False)
    header = [
        "# The development and CI lock of biodream: written by `make lock` (tools/lock.py),",
        "# do not edit. torch is pinned by version in the Makefile, not here; nor are the",
        "# CUDA-only packages it pulls on Linux:",
        *(f"#   {line}" for line in left_out),
        HASH_LINE + dependencies_sha256(),
    ]
    LOCK.write_text("\n".join(header) + "\n" + body)
    return LOCK


def locked_packages_text(text: str) -> list[str]:
    return [
        normalize(m.group(1))
        for m in re.finditer(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==", text, flags=re.MULTILINE)
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the lock disagrees")
    args = parser.parse_args(argv)
    if args.check:
        if not LOCK.exists():
            print(f"lock: {LOCK.relative_to(ROOT)} is missing: run `make lock`")
            return 1
        problems = disagreements()
        for problem in problems:
            print(f"lock: {problem}")
        if problems:
            return 1
        print(f"lock: {LOCK.relative_to(ROOT)} matches pyproject.toml")
        return 0
    print(f"wrote {write_lock().relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

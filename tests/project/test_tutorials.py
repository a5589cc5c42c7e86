"""The tutorials run as written (docs/tutorials/*.md).

Each page's ```python and ```bash blocks run in order in a fresh folder: the python blocks
in one interpreter (one namespace, as a notebook), each bash block in `bash -euo pipefail`
with this environment's `biodream` and `python` first on PATH. Blocks fenced with any other
language (```text) are shown, not run. The pages keep their own sizes tiny (the `debug`
preset), so what a reader runs is what the test runs; each page takes well under a minute.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TUTORIALS = ROOT / "docs" / "tutorials"
PAGES = sorted(p for p in TUTORIALS.glob("[0-9]*.md"))
FENCE = re.compile(r"^```(python|bash)[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)

DRIVER = r"""
import json, subprocess, sys, time
blocks = json.load(open(sys.argv[1]))
ns = {"__name__": "__main__"}
for i, (lang, code) in enumerate(blocks):
    t = time.perf_counter()
    print(f"--- block {i + 1} ({lang})", flush=True)
    if lang == "python":
        exec(compile(code, f"<block {i + 1}>", "exec"), ns)
    else:
        subprocess.run(["bash", "-euo", "pipefail", "-c", code], check=True)
    sys.stdout.flush()
    print(f"--- block {i + 1}: {time.perf_counter() - t:.1f} s", flush=True)
"""


def blocks(page: Path) -> list[tuple[str, str]]:
    """The page's (language, code) blocks to run, in order."""
    return [(lang, code) for lang, code in FENCE.findall(page.read_text())]


def run_page(page: Path, where: Path, timeout: float = 240) -> tuple[float, str]:
    where.mkdir(parents=True, exist_ok=True)
    (where / ".blocks.json").write_text(json.dumps(blocks(page)))
    (where / ".driver.py").write_text(DRIVER)
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    t = time.perf_counter()
    p = subprocess.run(
        [sys.executable, ".driver.py", ".blocks.json"],
        cwd=where, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 0, f"{page.name} failed:\n{out[-4000:]}"
    return time.perf_counter() - t, out


def test_there_are_five_tutorials_each_with_code():
    assert [p.name[0] for p in PAGES] == list("12345")
    for p in PAGES:
        langs = [lang for lang, _ in blocks(p)]
        assert langs, f"{p.name}: no python or bash block"


def test_every_tutorial_is_in_the_site_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    for p in PAGES:
        assert f"tutorials/{p.name}" in nav, p.name


@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_tutorial_runs_as_written(page, tmp_path):
    seconds, out = run_page(page, tmp_path / page.stem)
    print(f"{page.name}: {seconds:.1f} s")
    assert seconds < 180, f"{page.name} took {seconds:.0f} s: keep the tutorials tiny"

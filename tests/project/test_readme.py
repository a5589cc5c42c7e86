"""The README's promises (the project's front door): at most 150 lines, its two quick starts
run as written, and every relative link lands on a file of the repository.

The quick starts are run with smaller sizes swapped in (QUICK_SIZES): the `debug` preset
and 4 games (and one training process for `reproduce`), so that they take seconds;
everything else is the README's text.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"

QUICK_SIZES = {
    "python": [('"authors"', '"debug"'), ("games=500", "games=4"), ("(2, 500)", "(2, 4)")],
    "bash": [
        ("--games 500", "--games 4 --preset debug"),
        ("--games 100", "--games 4 --preset debug -j 1"),
    ],
}
"""What the test swaps in the README's quick starts: (the README's text, the test's)."""


def section_block(heading: str, lang: str) -> str:
    text = README.read_text()
    part = text[text.index(heading) :]
    m = re.search(rf"^```{lang}\n(.*?)^```", part, re.MULTILINE | re.DOTALL)
    assert m, f"no ```{lang} block under {heading!r}"
    return m.group(1)


def tiny(code: str, lang: str) -> str:
    for readme_text, ours in QUICK_SIZES[lang]:
        assert readme_text in code, f"the README's quick start no longer has {readme_text!r}"
        code = code.replace(readme_text, ours)
    return code


def run(cmd: list[str], where: Path) -> str:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    p = subprocess.run(cmd, cwd=where, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, (p.stdout + p.stderr)[-4000:]
    return p.stdout


def test_readme_is_at_most_150_lines():
    n = len(README.read_text().splitlines())
    assert n <= 150, f"README.md has {n} lines"


def test_quick_starts_are_short():
    py = section_block("## Quick start: Python", "python").strip().splitlines()
    sh = section_block("## Quick start: command line", "bash").strip().splitlines()
    assert len(py) <= 10 and len(sh) == 3, (len(py), len(sh))


def test_python_quick_start_runs(tmp_path):
    code = tiny(section_block("## Quick start: Python", "python"), "python")
    out = run([sys.executable, "-c", code], tmp_path)
    assert "figure:" in out and (tmp_path / "runs" / "quick" / "reward.png").exists()


def test_cli_quick_start_runs(tmp_path):
    code = tiny(section_block("## Quick start: command line", "bash"), "bash")
    run(["bash", "-euo", "pipefail", "-c", code], tmp_path)
    assert (tmp_path / "runs" / "cli" / "dream").is_dir()
    assert (tmp_path / "runs" / "fig2c" / "stats.txt").exists()


def test_every_relative_link_of_the_readme_is_a_file():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)\s]+)\)", text)
    relative = [t.split("#")[0] for t in targets if not re.match(r"[a-z]+:|#", t)]
    assert relative, "the README links no file"
    missing = sorted({t for t in relative if not (ROOT / t).is_file()})
    assert not missing, f"README links to no file of the repository: {missing}"

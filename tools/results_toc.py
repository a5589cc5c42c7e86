"""docs/results.md's contents list, made from its headings.

``python tools/results_toc.py`` rewrites the list under the ``## Contents`` heading
(``--check``: exit 1 if it is stale). The anchors are GitHub's; tests/project/test_docs.py checks
that every link of the page lands on a heading."""

from __future__ import annotations

import re
import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "docs" / "results.md"


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def headings(text: str) -> list[tuple[int, str]]:
    out, fence = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        m = re.match(r"(#{2,3}) (.+)", line)
        if m and not fence:
            out.append((len(m.group(1)), m.group(2).strip()))
    return out


def contents(text: str) -> str:
    lines = []
    for level, h in headings(text):
        if h == "Contents":
            continue
        lines.append(f"{'  ' * (level - 2)}- [{h}](#{anchor(h)})")
    return "\n".join(lines)


def rewrite(text: str) -> str:
    """The page with its contents list (the first paragraph under ``## Contents``) remade."""
    start = text.index("## Contents\n\n") + len("## Contents\n\n")
    end = text.index("\n\n", start)
    return text[:start] + contents(text) + text[end:]


if __name__ == "__main__":
    new = rewrite(PAGE.read_text())
    if "--check" in sys.argv:
        sys.exit(0 if new == PAGE.read_text() else 1)
    PAGE.write_text(new)

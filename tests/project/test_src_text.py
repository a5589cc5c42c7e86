"""The package's text says what things are and do, not where they came from: no tracker
number in src/ (history lives in git and docs/results.md; a pointer to a study names its
folder, docs/results/<study>/, or its section of docs/results.md)."""

import re
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"
TRACKER = re.compile(r"issues?\s+\d+", re.IGNORECASE)  # also across a line break


def _text_files() -> list[Path]:
    files = []
    for path in sorted(SRC.rglob("*")):
        if not path.is_file() or "__pycache__" in path.parts or ".egg-info" in str(path):
            continue
        try:
            path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        files.append(path)
    return files


def test_the_pattern_finds_a_tracker_number():
    assert TRACKER.search("a reward baseline in dreams (issue 15)")
    assert TRACKER.search("Issue 25's screening") and TRACKER.search("issues 25 and 26")
    assert TRACKER.search("the ceiling of issue\n    25")
    assert not TRACKER.search("an issue with the ball") and not TRACKER.search("issued 3")


def test_no_file_under_src_names_an_issue_number():
    files = _text_files()
    assert any(p.name == "config.py" for p in files)
    hits = []
    for p in files:
        text = p.read_text(encoding="utf-8")
        for m in TRACKER.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            hits.append(f"{p.relative_to(SRC)}:{line}: {' '.join(m.group().split())}")
    assert not hits, "say what it is or does, not its issue:\n" + "\n".join(hits)

"""The docs say only what is true today (issue 28): every link of results.md and the README
lands on a heading, results.md's contents list is its headings, each summary row links to
its section, and every number the README quotes from the results is in results.md."""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import results_toc  # noqa: E402

RESULTS = ROOT / "docs" / "results.md"


def anchors(page: Path) -> set[str]:
    return {results_toc.anchor(h) for _, h in results_toc.headings(page.read_text())}


def links(text: str) -> list[str]:
    return re.findall(r"\]\(#([^)\s]+)\)", text)


def test_anchor_follows_github():
    assert results_toc.anchor("SPEC §6b: the authors' (Fig 2C)") == "spec-6b-the-authors-fig-2c"
    assert results_toc.anchor("after 40 × 5,000 games") == "after-40--5000-games"


def test_every_link_of_results_lands_on_a_heading():
    text, have = RESULTS.read_text(), anchors(RESULTS)
    bad = sorted({a for a in links(text) if a not in have})
    assert not bad, f"results.md links to no heading: {bad}"


def test_every_results_link_from_the_readme_lands():
    readme = (ROOT / "README.md").read_text()
    have = anchors(RESULTS)
    bad = [a for a in re.findall(r"docs/results\.md#([^)\s]+)", readme) if a not in have]
    assert not bad, bad
    own = anchors(ROOT / "README.md") | {results_toc.anchor(h) for h in re.findall(
        r"(?m)^#{1,3} (.+)", readme)}  # fmt: skip
    assert not [a for a in links(readme) if a not in own]


def test_the_contents_are_the_headings():
    text = RESULTS.read_text()
    assert results_toc.rewrite(text) == text, "run: python tools/results_toc.py"
    assert text.rstrip().endswith(text[text.index("## Not run yet") :].rstrip())  # last


def test_each_summary_row_links_to_a_section():
    text, have = RESULTS.read_text(), anchors(RESULTS)
    table = text[text.index("## Summary") :].split("\n\n")[1]
    rows = [r for r in table.splitlines()[2:] if r.startswith("|")]
    assert len(rows) >= 10
    for r in rows:
        first = links(r.split("|")[1])
        assert first and first[0] in have, r[:60]


def test_the_readmes_result_numbers_are_in_results():
    readme = (ROOT / "README.md").read_text()
    part = readme[readme.index("## Results and speed") :]
    part = part[: part.index("`docs/performance.md`")]
    numbers = re.findall(r"[-+]?\d+\.\d+", part)
    assert len(numbers) >= 5
    results = RESULTS.read_text()
    missing = [n for n in numbers if n not in results]
    assert not missing, f"README quotes numbers results.md does not hold: {missing}"

"""The docs say only what is true today (issue 28): every link of results.md and the README
lands on a heading, results.md's contents list is its headings, each summary row links to
its section, and every number the README quotes from the results is in results.md."""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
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
    part = readme[readme.index("## Results") :]
    part = part[: part.index("## Where to go next")]
    numbers = re.findall(r"[-+]?\d+\.\d+", part)
    assert len(numbers) >= 5
    results = RESULTS.read_text()
    missing = [n for n in numbers if n not in results]
    assert not missing, f"README quotes numbers results.md does not hold: {missing}"


def committed_numbers() -> str:
    """results.md and every report, table and protocol committed under docs/results/."""
    files = [RESULTS, *sorted((ROOT / "docs" / "results").rglob("*.txt"))]
    files += sorted((ROOT / "docs" / "results").rglob("*.md"))
    return "\n".join(f.read_text(errors="replace") for f in files)


def test_every_number_of_the_findings_is_in_a_committed_file():
    """The findings copy their numbers; they never compute one (issue: the front door)."""
    have = committed_numbers()
    pages = [*sorted((ROOT / "docs" / "findings").glob("*.md")), ROOT / "docs" / "index.md"]
    for page in pages:
        text = re.sub(r"https?://\S+|arXiv:\S+", "", page.read_text())  # not results
        numbers = set(re.findall(r"(?<![\w.])[-+]?\d+\.\d+(?:e-\d+)?", text))
        missing = sorted(n for n in numbers if n not in have and n.lstrip("+") not in have)
        assert not missing, f"{page.name} quotes numbers no committed file holds: {missing}"


def test_the_findings_link_their_sections_of_results():
    have = anchors(RESULTS)
    for page in sorted((ROOT / "docs" / "findings").glob("*.md")):
        text = page.read_text()
        targets = re.findall(r"\(\.\./results\.md#([^)\s]+)\)", text)
        assert len(targets) >= 3, page.name
        assert not [a for a in targets if a not in have], page.name
        assert len(re.findall(r"!\[[^\]]*\]\(\.\./results/[^)]+\.png\)", text)) >= 1, page.name


def test_user_pages_cite_the_model_page_not_the_spec():
    """SPEC is not public: a "SPEC §N" on a page a user reads must be the model page's §N,
    so the front-door pages link the section instead of naming SPEC."""
    pages = [ROOT / "README.md", *(ROOT / "docs" / p for p in (
        "index.md", "getting-started.md", "glossary.md"))]  # fmt: skip
    pages += sorted((ROOT / "docs" / "tutorials").glob("*.md"))
    pages += sorted((ROOT / "docs" / "findings").glob("*.md"))
    for page in pages:
        assert not re.search(r"SPEC §\d", page.read_text()), page.name
    model = (ROOT / "docs" / "model.md").read_text()
    for section in ("§1", "§2", "§3", "§4", "§5", "§6", "§6a", "§6b", "§7", "§8"):
        assert re.search(rf"^#+ {section} ", model, re.MULTILINE), section


def test_every_spec_section_the_code_cites_is_on_the_model_page():
    cited = set()
    for f in (ROOT / "src").rglob("*.py"):
        cited |= set(re.findall(r"SPEC §(\d+[a-z]?)", f.read_text()))
    model = (ROOT / "docs" / "model.md").read_text()
    have = set(re.findall(r"^#+ §(\d+[a-z]?) ", model, re.MULTILINE))
    assert cited and cited <= have, sorted(cited - have)


def _hooks():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hooks", ROOT / "docs/reference/hooks.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_docs_hook_finds_a_missing_docstring(tmp_path):
    pkg = tmp_path / "toypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        '"""A toy."""\n\n\ndef documented():\n    """Yes."""\n\n\ndef bare():\n    pass\n\n\n'
        'class Thing:\n    """A thing."""\n\n    def method(self):\n        pass\n'
    )
    hooks = _hooks()
    assert hooks.missing("toypkg", None, tmp_path) == ["toypkg.bare"]
    assert hooks.missing("toypkg.Thing", None, tmp_path) == ["toypkg.Thing.method"]
    assert hooks.missing("toypkg.Thing", False, tmp_path) == []
    assert hooks.missing("toypkg", ["documented", "gone"], tmp_path) == ["toypkg.gone (not found)"]
    page = "# x\n\n::: toypkg.Thing\n    options:\n      members: [method]\n\ntext\n"
    assert hooks.directives(page) == [("toypkg.Thing", ["method"])]


def test_every_name_the_api_reference_documents_has_a_docstring():
    hooks = _hooks()
    pages = sorted((ROOT / "docs" / "reference").glob("*.md"))
    found = [hooks.directives(p.read_text()) for p in pages]
    documented = [d for ds in found for d in ds]
    names = {path for path, _ in documented}
    for name in ("resolve", "Config", "train", "load_run", "Run", "load_metrics", "plot_run",
                 "DreamEnv"):  # fmt: skip
        assert any(n.endswith("." + name) for n in names), name
    assert "biodream.experiments.curve_stats" in names
    missing = [m for path, members in documented for m in hooks.missing(path, members)]
    assert not missing, missing


def test_the_strict_build_fails_on_a_broken_link(tmp_path):
    import shutil
    import subprocess
    import sys

    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    if mkdocs is None:
        import pytest

        pytest.skip("mkdocs is not installed (the dev extra)")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\n[gone](nowhere.md)\n")
    config = (ROOT / "mkdocs.yml").read_text()
    keep = config[config.index("validation:") : config.index("hooks:")]
    (tmp_path / "mkdocs.yml").write_text(f"site_name: t\nstrict: true\n{keep}")
    p = subprocess.run([mkdocs, "build", "--strict"], cwd=tmp_path,
                       capture_output=True, text=True, env={**__import__("os").environ,
                       "NO_MKDOCS_2_WARNING": "1"})  # fmt: skip
    assert p.returncode != 0 and "nowhere.md" in p.stdout + p.stderr

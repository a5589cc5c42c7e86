"""MkDocs hook (mkdocs.yml, ``hooks:``): every public name the API reference documents has a
docstring. mkdocstrings leaves an undocumented member out of the page without a word; this
hook logs a warning for it instead, and ``mkdocs build --strict`` (``make docs``) fails on it.

What is checked, per ``::: path`` directive of a page under ``reference/``: the object
itself; with an explicit ``members: [...]`` option, each member named; without one, every
public function and class of a module and every public method of a class (attributes are
checked only where named). ``members: false`` checks the object alone.
"""

from __future__ import annotations

import logging
import re
import textwrap
from functools import cache
from pathlib import Path
from typing import Any

import yaml

log = logging.getLogger("mkdocs.hooks.docstrings")

DIRECTIVE = re.compile(r"^::: ([\w.]+)[ \t]*\n((?:[ \t]+.*\n|[ \t]*\n)*)", re.MULTILINE)
ROOT = Path(__file__).resolve().parents[2]


@cache
def _package(name: str, search_path: str) -> Any:
    import griffe

    return griffe.load(name, search_paths=[search_path], resolve_aliases=False)


def find(path: str, search_path: str | Path = ROOT / "src") -> Any:
    """The griffe object of a dotted ``path`` (``biodream.experiments.curve_stats.auc``)."""
    package, _, rest = path.partition(".")
    obj = _package(package, str(search_path))
    return obj[rest] if rest else obj


def missing(path: str, members: Any = None, search_path: str | Path = ROOT / "src") -> list[str]:
    """The dotted names under ``path`` (as a ``::: path`` directive with this ``members``
    option shows them) that have no docstring; a path that does not exist is reported too."""
    try:
        obj = find(path, search_path)
    except (KeyError, ModuleNotFoundError, ImportError) as err:
        return [f"{path} (not found: {type(err).__name__})"]
    out = [] if obj.docstring and obj.docstring.value.strip() else [path]
    if members is False or not (obj.is_module or obj.is_class):
        return out
    if isinstance(members, list):
        names = [str(m) for m in members]
    else:
        kinds = ("function", "class") if obj.is_module else ("function",)
        names = [
            n
            for n, m in obj.members.items()
            if not n.startswith("_") and not m.is_alias and m.kind.value in kinds
        ]
    for name in names:
        member = obj.members.get(name)
        if member is None:
            out.append(f"{path}.{name} (not found)")
        elif member.is_alias or not (member.docstring and member.docstring.value.strip()):
            out.append(f"{path}.{name}")
    return out


def directives(markdown: str) -> list[tuple[str, Any]]:
    """(path, ``members`` option or None) of each ``::: path`` block of a page."""
    out = []
    for m in DIRECTIVE.finditer(markdown if markdown.endswith("\n") else markdown + "\n"):
        options = yaml.safe_load(textwrap.dedent(m.group(2))) or {}
        members = (options.get("options") or {}).get("members")
        out.append((m.group(1), members))
    return out


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if page.file.src_uri.startswith("reference/"):
        for path, members in directives(markdown):
            for name in missing(path, members):
                log.warning("%s: %s is documented but has no docstring", page.file.src_uri, name)
    return markdown

"""Every relative link of the README, CHANGELOG.md and docs/ leads somewhere: its file exists, and its
``#anchor`` names a heading of that page, as GitHub makes a heading's anchor. A heading renamed or a page
moved fails here instead of in a reader's browser."""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")  # [text](target); an image's ![...](...) is left out
HEADING = re.compile(r"#{1,6}\s+(.*)")


def prose_lines(text: str) -> list[tuple[int, str]]:
    """The page's lines outside fenced code blocks, with their line numbers."""
    lines, in_code = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            in_code = not in_code
        elif not in_code:
            lines.append((number, line))
    return lines


def heading_anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, letters, digits, spaces, hyphens and underscores kept (code
    marks, punctuation and symbols such as × dropped), spaces made hyphens."""
    kept = "".join(c for c in heading.strip().lower() if unicodedata.category(c)[0] in "LNM" or c in " -_")
    return kept.replace(" ", "-")


def page_anchors(page: Path) -> set[str]:
    """Every heading's anchor; a repeated heading's later ones get GitHub's ``-1``, ``-2``."""
    anchors, seen = set(), {}
    for _, line in prose_lines(page.read_text()):
        if match := HEADING.match(line):
            anchor = heading_anchor(match.group(1))
            anchors.add(anchor if anchor not in seen else f"{anchor}-{seen[anchor]}")
            seen[anchor] = seen.get(anchor, 0) + 1
    return anchors


def test_heading_anchor_follows_github():
    assert heading_anchor("Seeds stacked (`benchmarks/bench_stacked.py`)") == "seeds-stacked-benchmarksbench_stackedpy"
    assert heading_anchor("Seeds stacked: S runs as S·m networks") == "seeds-stacked-s-runs-as-sm-networks"
    assert heading_anchor("Against the first release's scalar env") == "against-the-first-releases-scalar-env"


@pytest.mark.parametrize("page", PAGES, ids=[page.name for page in PAGES])
def test_every_relative_link_resolves(page):
    broken = []
    for number, line in prose_lines(page.read_text()):
        for target in LINK.findall(line):
            if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto: ...: not this repository's
                continue
            path, _, anchor = target.partition("#")
            destination = (page.parent / path) if path else page
            if not destination.exists():
                broken.append(f"line {number}: {target} (no such file)")
            elif anchor and destination.suffix == ".md" and anchor not in page_anchors(destination):
                broken.append(f"line {number}: {target} (no heading with that anchor)")
    assert not broken, f"{page.name}: " + "; ".join(broken)

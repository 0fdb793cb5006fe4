"""Every Python block of README.md and of the documentation pages runs as written (sybil).

Blocks of one page share a namespace, in page order, and run in a temporary folder. A block too
slow for the test suite is marked ``<!-- skip: next "why" -->`` just above it; a mark without a
reason is an error.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sybil import Sybil
from sybil.parsers.markdown import PythonCodeBlockParser, SkipParser

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", ROOT / "REPRODUCTION.md", ROOT / "MULTIUAV.md",
         *sorted((ROOT / "docs").glob("*.md"))]
#: Pages whose blocks take a minute or more (a joint plan, a training): run first (conftest).
SLOW_PAGES = {"getting-started.md"}
SYBIL = Sybil(parsers=[PythonCodeBlockParser(), SkipParser()])
SKIP = re.compile(r"<!--+\s*skip:\s*(\w+)(.*?)-->", re.S)


@pytest.mark.parametrize(
    "page", [pytest.param(p, marks=pytest.mark.slow(minutes=1.5)) if p.name in SLOW_PAGES
             else p for p in PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_block_runs(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a block writes nothing into the checkout
    for example in SYBIL.parse(page):
        example.evaluate()


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_skipped_block_says_why(page):
    for action, rest in SKIP.findall(page.read_text()):
        if action == "next":
            assert rest.strip().strip('"'), f"{page.name}: a skip mark without a reason"


def test_the_pages_hold_python_blocks():
    counts = {p.name: len(list(SYBIL.parse(p))) for p in PAGES}
    assert counts["README.md"] >= 4, counts  # the quickstart

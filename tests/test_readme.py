"""Every generated result block in the README and docs/results/history.md equals the report file it names
(scripts/update_readme.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("_update_readme", ROOT / "scripts" / "update_readme.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("page", ["README.md", "docs/results/history.md"])
def test_readme_blocks_match_the_report_files(page):
    tool = _tool()
    assert page in tool.PAGES
    text = (ROOT / page).read_text()
    blocks = tool.BLOCK.findall(text)
    assert blocks, f"{page} has no generated result block"
    assert tool.render(text) == text, f"{page} result blocks are stale: run scripts/update_readme.py"


def test_a_changed_figure_is_detected(tmp_path):
    tool = _tool()
    text = (ROOT / "README.md").read_text()
    m = next(b for b in tool.BLOCK.finditer(text) if "|" in b.group("body"))   # a table block
    tampered = text[:m.start("body")] + m.group("body").replace("|", "| 99.9 |", 1) + text[m.end("body"):]
    assert tool.render(tampered) != tampered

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


@pytest.mark.parametrize("doc", ["README.md", "docs/results/history.md"])
def test_readme_blocks_match_the_report_files(doc):
    tool = _tool()
    assert doc in tool.DOCS
    text = (ROOT / doc).read_text()
    blocks = tool.BLOCK.findall(text)
    assert blocks, f"{doc} has no generated result block"
    assert tool.render(text) == text, f"{doc} result blocks are stale: run scripts/update_readme.py"


def test_a_changed_figure_is_detected(tmp_path):
    tool = _tool()
    text = (ROOT / "README.md").read_text()
    m = next(b for b in tool.BLOCK.finditer(text) if "|" in b.group("body"))   # a table block
    tampered = text[:m.start("body")] + m.group("body").replace("|", "| 99.9 |", 1) + text[m.end("body"):]
    assert tool.render(tampered) != tampered


def test_main_part_stops_before_the_first_section(tmp_path, monkeypatch):
    tool = _tool()
    (tmp_path / "t.md").write_text("# Title\n\nrows\n\n| a |\n\n## The paper's Table I\n\n| paper |\n")
    monkeypatch.setattr(tool, "ROOT", tmp_path)
    assert tool.generated("t.md#main") == "rows\n\n| a |\n"
    assert "| paper |" in tool.generated("t.md")
    assert "#### The paper's Table I" in tool.generated("t.md")       # nested under the embedding section

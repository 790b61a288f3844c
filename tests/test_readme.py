"""Every generated result block in the README and docs/results/history.md equals the report file it names
(scripts/update_readme.py)."""

from __future__ import annotations

import importlib.util
import re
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


def _blocks_tool():
    spec = importlib.util.spec_from_file_location("_run_readme_blocks", ROOT / "scripts" / "run_readme_blocks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_ci_runs_the_readmes_runnable_blocks_and_the_first_is_the_quick_start():
    blocks = _blocks_tool().runnable_blocks((ROOT / "README.md").read_text())
    assert len(blocks) >= 2
    first = [line.split("#")[0].strip() for line in blocks[0][1].splitlines()]
    assert first == ["make demo", "make test"], "the quick start's two commands, which CI runs as printed"
    assert "scripts/run_readme_blocks.py" in (ROOT / ".ci" / "run").read_text()
    text = "x\n<!-- runnable -->\n```bash\necho hi\n```\n\n```bash\nnot marked\n```\n"
    assert _blocks_tool().runnable_blocks(text) == [(4, "echo hi\n")]


def _commands(body: str) -> list[str]:
    """The shell commands of a block body: continuation lines joined, comments dropped, split at && / ;."""
    text = re.sub(r"\\\n\s*", " ", body)
    cmds = []
    for line in text.splitlines():
        line = re.sub(r"(^|\s)#.*$", "", line).strip()
        cmds += [c.strip() for c in re.split(r"&&|;", line) if c.strip()]
    return cmds


def test_every_atap_command_and_script_in_the_readme_exists_as_printed():
    """Blocks that CI does not run (studies of hours) still name real subcommands, flags and scripts."""
    import shlex

    from atap.cli import build_parser

    text = (ROOT / "README.md").read_text()
    checked = 0
    for body in re.findall(r"^```(?:bash|sh)\n(.*?)^```", text, re.M | re.S):
        for cmd in _commands(body):
            argv = shlex.split(cmd)
            if "$" in cmd or "=" in argv[0]:
                continue                                   # shell variables: expanded at run time
            if argv[0] in ("atap", ".venv/bin/atap"):
                try:
                    build_parser().parse_args(argv[1:])
                except SystemExit as exc:
                    raise AssertionError(f"README command does not parse: {cmd}") from exc
                checked += 1
            elif argv[0] == ".venv/bin/python" and argv[1].endswith(".py"):
                assert (ROOT / argv[1]).is_file(), f"README names a missing script: {cmd}"
                checked += 1
    assert checked >= 10

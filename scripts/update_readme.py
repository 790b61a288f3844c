"""Rewrite the generated result blocks of the README and docs/results/history.md from the report files
``atap report`` wrote.

    .venv/bin/python scripts/update_readme.py          # rewrite both files in place
    .venv/bin/python scripts/update_readme.py --check  # exit 1 when a block differs from its file

A block is the text between ``<!-- BEGIN generated: PATH -->`` and ``<!-- END generated -->``; it is
replaced by the file at PATH (relative to the repository root) without its "# " title line, so no
figure in those blocks is typed by hand. The file's "## " sections become "#### " headings, so they nest
under the section that embeds them. ``PATH#main`` keeps only the file's text before its first "## "
section (a table without the paper's table appended to it). ``tests/test_readme.py`` runs the check.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("README.md", "docs/results/history.md")   #: the files with generated blocks
BLOCK = re.compile(r"(<!-- BEGIN generated: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- END generated -->)", re.S)


def generated(path: str) -> str:
    """The block body for report file ``path`` (``path#main``: up to its first "## " section): its text
    without "# " title lines, ending in a newline."""
    path, _, part = path.partition("#")
    lines = (ROOT / path).read_text().splitlines()
    if part == "main":
        cut = [i for i, line in enumerate(lines) if line.startswith("## ")]
        lines = lines[:cut[0]] if cut else lines
    lines = ["#### " + line[3:] if line.startswith("## ") else line for line in lines if not line.startswith("# ")]
    return "\n".join(lines).strip() + "\n"


def render(readme: str) -> str:
    """README text with every generated block rewritten from its file."""
    return BLOCK.sub(lambda m: m.group(1) + generated(m.group("path")) + m.group(4), readme)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("files", nargs="*", default=[str(ROOT / f) for f in DOCS])
    a = ap.parse_args()
    stale = []
    for f in a.files:
        text = Path(f).read_text()
        new = render(text)
        if a.check:
            stale += [f] if new != text else []
            continue
        Path(f).write_text(new)
        print(f"rewrote {len(BLOCK.findall(text))} generated block(s) in {f}")
    if stale:
        print(f"generated blocks are stale in {', '.join(stale)}: run scripts/update_readme.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Run the README's shell blocks that are marked runnable, as printed (``.ci/run`` calls this; the first
marked block, the quick start, runs ``make demo`` and ``make test``).

A block is runnable when the line before its opening fence is ``<!-- runnable -->`` (text may follow
``runnable`` inside the comment). Each runs in the repository root under ``bash -euo pipefail``, with
``.venv/bin`` first on PATH, so a renamed flag, a moved script or a broken command fails here.
Blocks that are not marked (studies of hours) are not run; ``tests/test_readme.py`` parses their ``atap``
commands with the CLI's parser and checks the scripts they name.

Run: .venv/bin/python scripts/run_readme_blocks.py [--list] [--doc README.md] [--timeout 3600]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^<!-- runnable\b[^\n]*-->\n```(?:bash|sh)\n(?P<body>.*?)^```", re.M | re.S)


def runnable_blocks(text: str) -> list[tuple[int, str]]:
    """(line number of the first command, body) of every block marked runnable in ``text``."""
    return [(text.count("\n", 0, m.start()) + 3, m.group("body")) for m in BLOCK.finditer(text)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--doc", default="README.md", help="the Markdown file, relative to the repository root")
    ap.add_argument("--list", action="store_true", help="print the runnable blocks, run nothing")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per block (default 3600)")
    args = ap.parse_args()
    blocks = runnable_blocks((ROOT / args.doc).read_text())
    if not blocks:
        print(f"{args.doc}: no block is marked <!-- runnable -->", file=sys.stderr)
        return 1
    env = dict(os.environ, PATH=f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    failed = []
    for line, body in blocks:
        print(f"--- {args.doc}:{line}\n{body}", end="", flush=True)
        if args.list:
            continue
        t0 = time.monotonic()
        try:
            rc = subprocess.run(["bash", "-euo", "pipefail", "-c", body], cwd=ROOT, env=env,
                                timeout=args.timeout).returncode
        except subprocess.TimeoutExpired:
            rc = "timeout"
        print(f"--- {args.doc}:{line}: exit {rc} in {time.monotonic() - t0:.0f} s", flush=True)
        if rc != 0:
            failed.append(line)
    if failed:
        print(f"{args.doc}: the blocks at lines {failed} failed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Compare two results directories row by row: the behaviour check of a refactor.

    python scripts/compare_results.py results/dev results/dev_head [--seeds 0-9] [--backend NAME]
        [--where sim.world.sensor=l515 ...] [--out FILE.md]

Rows are matched on (task, seed, method). Every field must be equal except those that name the
code rather than its behaviour: the key and config hash, timings, runtime and the schema version,
and any nested timing named ``t_*_s`` (older rows kept the gt-grasp planning time in its terms);
``sim`` (absent before schema 2) is ignored, and ``config`` is compared on the keys both rows have
(fields a later commit added are listed, not compared). Floats compare exactly, NaN equal to NaN.
``--backend`` keeps the rows of one simulation backend (``sim.world.backend``; rows without it are
PyBullet's), for directories that hold both; ``--where PATH=VALUE`` (repeatable) keeps the rows whose dotted
field equals VALUE (read as JSON when it parses, numbers by value), for directories that hold several worlds of
one method. Prints one line per differing row and a summary
(``--out`` also writes them as markdown); exit status 1 when any row differs or is missing.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import re
import sys
from pathlib import Path

IGNORED = {"key", "config_hash", "timings", "runtime", "schema", "sim"}
TIMING = re.compile(r"t_\w+_s")


def where(text: str) -> tuple[list[str], object]:
    """``PATH=VALUE`` -> (the dotted path's keys, VALUE as JSON, or the string when it does not parse)."""
    path, sep, value = text.partition("=")
    if not sep or not path:
        raise argparse.ArgumentTypeError(f"--where wants PATH=VALUE, got {text!r}")
    try:
        return path.split("."), json.loads(value)
    except ValueError:
        return path.split("."), value


def _matches(row: dict, conditions) -> bool:
    for keys, value in conditions:
        v = row
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        if diff(v, value):                     # the same equality as the row comparison
            return False
    return True


def read_rows(path: Path, backend: str | None = None, conditions=()) -> dict[tuple, dict]:
    """{(task, seed, method): row} of results.jsonl (or .jsonl.gz) in ``path``; with ``backend``, only
    that backend's rows; with ``conditions`` ((keys, value) pairs, :func:`where`), only the rows matching all."""
    files = [path / "results.jsonl", path / "results.jsonl.gz"]
    f = next((p for p in files if p.exists()), None)
    if f is None:
        sys.exit(f"no results.jsonl(.gz) in {path}")
    opener = gzip.open if f.suffix == ".gz" else open
    rows = {}
    with opener(f, "rt") as fh:
        for line in fh:
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if ((backend is None or r.get("sim", {}).get("world", {}).get("backend", "pybullet") == backend)
                    and _matches(r, conditions)):
                rows[(r["task"], r["seed"], r["method"])] = r
    return rows


def diff(a, b, path: str = "") -> list[str]:
    """Paths where a and b differ (NaN equals NaN; ints and floats compare by value)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if isinstance(k, str) and TIMING.fullmatch(k):
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k} only in {'head' if k not in a else 'base'}")
            else:
                out += diff(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path} length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in diff(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    if a == b and (type(a) is type(b) or {type(a), type(b)} <= {int, float}):
        return []
    return [f"{path}: {a!r} != {b!r}"]


def common_keys(base: dict, head: dict) -> tuple[dict, set[str]]:
    """``head`` restricted (recursively) to the keys of ``base``, and the dotted keys it dropped."""
    added: set[str] = set()

    def walk(b, h, prefix):
        if not (isinstance(b, dict) and isinstance(h, dict)):
            return h
        out = {}
        for k, v in h.items():
            if k in b:
                out[k] = walk(b[k], v, f"{prefix}{k}.")
            else:
                added.add(prefix + k)
        return out
    return walk(base, head, ""), added


def parse_seeds(text: str) -> set[int]:
    out: set[int] = set()
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("head")
    ap.add_argument("--seeds", type=parse_seeds, default=None)
    ap.add_argument("--backend", default=None, help="compare only this simulation backend's rows")
    ap.add_argument("--where", type=where, action="append", default=[],
                    help="compare only rows whose dotted field equals the value (repeatable)")
    ap.add_argument("--out", default=None, help="also write the lines as a markdown file")
    args = ap.parse_args()
    base = read_rows(Path(args.base), args.backend, args.where)
    head = read_rows(Path(args.head), args.backend, args.where)
    keys = sorted(k for k in base if args.seeds is None or k[1] in args.seeds)
    n_same, n_diff, missing, added, lines = 0, 0, [], set(), []
    for k in keys:
        if k not in head:
            missing.append(k)
            continue
        b = {f: v for f, v in base[k].items() if f not in IGNORED}
        h = {f: v for f, v in head[k].items() if f not in IGNORED}
        h["config"], new = common_keys(b.get("config", {}), h.get("config", {}))
        added |= new
        d = diff(b, h)
        if d:
            n_diff += 1
            lines.append(f"DIFF {'/'.join(map(str, k))}: {'; '.join(d[:5])}{' ...' if len(d) > 5 else ''}")
        else:
            n_same += 1
    if added:
        lines.append(f"config fields only in head (not compared): {sorted(added)}")
    lines += [f"MISSING in head: {'/'.join(map(str, k))}" for k in missing]
    lines.append(f"{n_same} of {len(keys)} rows identical in every field but {sorted(IGNORED)}; "
                 f"{n_diff} differ, {len(missing)} missing")
    print("\n".join(lines))
    if args.out:
        Path(args.out).write_text(f"# Behaviour check: {args.base} against {args.head}\n\n"
                                  + "".join(f"- {line}\n" for line in lines))
    return 0 if n_diff == 0 and not missing else 1


if __name__ == "__main__":
    sys.exit(main())

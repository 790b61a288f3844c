"""Write docs/results/README.md, the index of the results directories, from docs/results/index.yaml and
each directory's committed files.

    .venv/bin/python scripts/update_results_index.py             # rewrite docs/results/README.md
    .venv/bin/python scripts/update_results_index.py --check     # exit 1 when it differs from what this would write
    .venv/bin/python scripts/update_results_index.py --root DIR  # another results tree (DIR/index.yaml -> DIR/README.md)

index.yaml is the hand-maintained part, prose only: for every directory under the root (``archive/``
excepted) ``name: {purpose: "...", status: current | superseded, superseded_by: <dir or null>}``. Every
other cell is derived from the directory's own files, so no figure in the index is typed by hand: the
split and seeds (from the rows, else from the runs' argv), the code commit(s) and the date of the first
run (runs.jsonl), the command (rebuilt from the first run's argv) and a headline, the Table I average FGS
of ``atap`` (else of the first method present) as ``atap report`` computes it (``atap.eval.report``).
Rows are read from results.jsonl, else from results.jsonl.gz. A directory whose files cannot be read
gets a cell saying so. A directory without an entry, or an entry without a directory or with a bad
field, is an error (exit 1, nothing written). ``tests/test_results_index.py`` runs the check.
"""

from __future__ import annotations

import argparse
import gzip
import shlex
import sys
import tempfile
from pathlib import Path

import yaml

from atap.cli import SPLITS, _seeds
from atap.eval.report import TASK_ORDER, _pct, load_rows, table_i
from atap.eval.results import RESULTS_FILE, code_label, read_runs

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
INDEX, OUT = "index.yaml", "README.md"
SKIP = {"archive"}                         #: directories the index leaves out
STATUSES = ("current", "superseded")
HEADLINE_METHOD = "atap"
COLUMNS = ("directory", "split / seeds", "code", "first run", "command", "headline", "status", "purpose")


# ---------------------------------------------------------------------------------------- index.yaml
def results_dirs(root: Path) -> list[str]:
    """The directories the index must cover: every one under ``root`` but SKIP and hidden ones."""
    return sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in SKIP and not p.name.startswith("."))


def load_index(root: Path) -> dict:
    data = yaml.safe_load((root / INDEX).read_text())
    return data if isinstance(data, dict) else {}


def problems(root: Path, index: dict) -> list[str]:
    """What is wrong between index.yaml and the directories (empty: nothing)."""
    dirs = set(results_dirs(root))
    out = [f"{d}/ has no entry in {INDEX}" for d in sorted(dirs - set(index))]
    out += [f"{INDEX} entry {name!r} names no directory" for name in index if name not in dirs]
    for name, e in index.items():
        if not isinstance(e, dict):
            out.append(f"{INDEX} entry {name!r} is not a mapping")
            continue
        if not isinstance(e.get("purpose"), str) or not e["purpose"].strip():
            out.append(f"{INDEX} entry {name!r} has no purpose")
        if e.get("status") not in STATUSES:
            out.append(f"{INDEX} entry {name!r}: status {e.get('status')!r} is not one of {', '.join(STATUSES)}")
        by = e.get("superseded_by")
        if by is not None and by not in dirs:
            out.append(f"{INDEX} entry {name!r}: superseded_by {by!r} names no directory")
        if by is not None and e.get("status") == "current":
            out.append(f"{INDEX} entry {name!r} is current but superseded_by {by!r}")
    return out


# ---------------------------------------------------------------------------------------- directory files
def rows_of(d: Path, seeds=None) -> tuple[list[dict], int]:
    """The rows of d/results.jsonl, else of d/results.jsonl.gz, as atap.eval.report.load_rows reads them
    (only those of ``seeds`` when given), and how many rows of other seeds the file holds."""
    gz = d / (RESULTS_FILE + ".gz")
    if (d / RESULTS_FILE).exists() or not gz.exists():
        return _load(d, seeds)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / RESULTS_FILE).write_bytes(gzip.decompress(gz.read_bytes()))
        return _load(Path(tmp), seeds)


def _load(d: Path, seeds) -> tuple[list[dict], int]:
    rows = load_rows(d)
    if seeds is None or all(r["seed"] in seeds for r in rows):
        return rows, 0
    kept = load_rows(d, seeds=seeds)        # variant labels from the kept rows' configs only
    return kept, len(rows) - len(kept)


def ranges(seeds) -> list[tuple[int, int]]:
    """Sorted distinct seeds as (first, last) runs of consecutive ones."""
    out: list[tuple[int, int]] = []
    for s in sorted(set(seeds)):
        if out and s == out[-1][1] + 1:
            out[-1] = (out[-1][0], s)
        else:
            out.append((s, s))
    return out


def _span(seeds, dash: str, sep: str) -> str:
    return sep.join(f"{a}" if a == b else f"{a}{dash}{b}" for a, b in ranges(seeds))


def run_seeds(runs: list[dict]) -> list[int]:
    """The seeds the runs asked for (an argv without seeds: its split's)."""
    out: list[int] = []
    for r in runs:
        argv = r.get("argv") or {}
        split = argv.get("split") or "dev"
        out += argv.get("seeds") or (_seeds(SPLITS[split]) if split in SPLITS else [])
    return out


def seeds_cell(rows: list[dict], runs: list[dict]) -> str:
    """Split name(s) and seed ranges (of the rows, else of the runs), and the tasks when not all three."""
    seeds = [r["seed"] for r in rows] if rows else run_seeds(runs)
    if not seeds:
        return "-"
    splits = [name for name, spec in SPLITS.items() if set(_seeds(spec)) & set(seeds)]
    text = " + ".join(f"`{s}`" for s in splits) + (" " if splits else "") + _span(seeds, "–", ", ")
    tasks = sorted({r["task"] for r in rows}, key=lambda t: (TASK_ORDER + (t,)).index(t)) if rows else []
    return text + (f"; {', '.join(tasks)}" if tasks and tasks != list(TASK_ORDER) else "")


def code_cell(runs: list[dict]) -> str:
    """The distinct commits the runs recorded (``code``), and how many recorded none."""
    labels = [code_label(r.get("code")) for r in runs]
    named = list(dict.fromkeys(x for x in labels if x != "-"))
    missing = labels.count("-")
    if not named:
        return "not recorded" if runs else "-"
    return ", ".join(named) + (f"; {missing} of {len(runs)} runs without one" if missing else "")


def date_cell(runs: list[dict]) -> str:
    dates = sorted(str(r["started_at"])[:10] for r in runs if r.get("started_at"))
    return dates[0] if dates else "-"


def command(argv: dict) -> str:
    """The ``atap bench`` command line of a run's argv (the options that decide its rows)."""
    parts = ["atap", "bench"]
    if argv.get("tasks") and list(argv["tasks"]) != list(TASK_ORDER):
        parts += ["--tasks", ",".join(argv["tasks"])]
    if argv.get("seeds"):
        parts += ["--seeds", _span(argv["seeds"], "-", ",")]
    elif argv.get("split"):
        parts += ["--split", argv["split"]]
    if argv.get("methods"):
        parts += ["--methods", ",".join(argv["methods"])]
    for opt in ("objects", "config"):
        if argv.get(opt):
            parts += [f"--{opt}", str(argv[opt])]
    for s in argv.get("set") or []:
        parts += ["--set", s]
    if argv.get("out"):
        parts += ["--out", str(argv["out"])]
    return shlex.join(parts)


def command_cell(runs: list[dict]) -> str:
    if not runs:
        return "-"
    more = f" (first of {len(runs)} runs)" if len(runs) > 1 else ""
    return f"`{command(runs[0].get('argv') or {})}`{more}"


def headline_cell(rows: list[dict], others: int, d: Path, variant: str | None = None) -> str:
    """Table I average FGS of the entry's ``headline`` variant when it names one, else of ``atap`` (the first of
    its variants), else of the first method present; ``others``: rows of seeds no run asked for, left out."""
    if not rows:
        nested = [p.name for p in sorted(d.iterdir()) if p.is_dir()
                  and any((p / f).exists() for f in (RESULTS_FILE, RESULTS_FILE + ".gz"))]
        return "no rows" + (f" (rows in {', '.join(f'`{n}/`' for n in nested)})" if nested else "")
    method = {r["variant"]: r["method"] for r in rows}
    table = table_i(rows)
    named = [e for e in table if e["variant"] == variant]
    if variant is not None and not named:
        raise ValueError(f"headline variant {variant!r} is not in the rows")
    mine = [e for e in table if method[e["variant"]] == HEADLINE_METHOD]
    pick = (named or mine or table)[0]
    avg = pick["average"]
    text = f"`{pick['variant']}` {_pct(avg['fgs'])} % FGS (n = {avg['n']})"
    text += f"; first of {len(mine)} `{HEADLINE_METHOD}` variants" if len(mine) > 1 and not named else ""
    return text + (f"; {others} row{'s' * (others != 1)} of seeds no run asked for left out" if others else "")


def _try(fn, *args):
    """(fn(*args), None), or (None, a cell saying why the files could not be read)."""
    try:
        return fn(*args), None
    except Exception as e:      # any unreadable file: say so in its cell, index the rest
        return None, f"unreadable ({type(e).__name__}: {str(e)[:80]})"


def _safe(fn, *args) -> str:
    value, error = _try(fn, *args)
    return error or value


# ---------------------------------------------------------------------------------------- the index
def row(root: Path, name: str, entry: dict) -> list[str]:
    d = root / name
    runs, bad_runs = _try(read_runs, d)
    runs = runs or []
    asked, _ = _try(lambda: set(run_seeds(runs)) or None)    # an odd argv: every row
    loaded, bad_rows = _try(rows_of, d, asked)
    rows, others = loaded or ([], 0)
    by = entry.get("superseded_by")
    status = entry["status"] + (f" by [{by}]({by}/)" if by else "")
    cells = [f"[{name}]({name}/)",
             _safe(seeds_cell, rows, runs),
             bad_runs or _safe(code_cell, runs),
             bad_runs or _safe(date_cell, runs),
             bad_runs or _safe(command_cell, runs),
             bad_rows or _safe(headline_cell, rows, others, d, entry.get("headline")),
             status,
             " ".join(entry["purpose"].split())]
    return [c.replace("|", "\\|") for c in cells]


def render(root: Path, index: dict) -> str:
    body = [row(root, name, e) for name, e in index.items()]
    counts = {s: sum(e["status"] == s for e in index.values()) for s in STATUSES}
    lines = ["# Results directories", "",
             f"Generated by `scripts/update_results_index.py` from `{INDEX}` (purpose and status, by hand) and "
             "each directory's own files (everything else); do not edit. Headline: the Table I average FGS "
             f"(mean of the per-task rates, as `atap report` computes it) of `{HEADLINE_METHOD}`, else of the "
             "first method present, over the directory's committed rows. Code: the commits `runs.jsonl` "
             "records. Command: the first run's `atap bench` options that decide its rows.", "",
             f"{len(index)} directories: " + ", ".join(f"{n} {s}" for s, n in counts.items()) + ".", "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "|".join(["---"] * len(COLUMNS)) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines) + "\n"


def _line(text: str, name: str) -> str | None:
    return next((line for line in text.splitlines() if line.startswith(f"| [{name}]({name}/)")), None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--root", type=Path, default=RESULTS, help="the results tree (default: docs/results)")
    a = ap.parse_args()
    if not (a.root / INDEX).exists():
        print(f"no {INDEX} in {a.root}", file=sys.stderr)
        return 1
    index = load_index(a.root)
    bad = problems(a.root, index)
    if bad:
        print("\n".join(bad), file=sys.stderr)
        return 1
    out = a.root / OUT
    text = render(a.root, index)
    if a.check:
        old = out.read_text() if out.exists() else ""
        if old != text:
            changed = [name for name in index if _line(old, name) != _line(text, name)]
            print(f"{out} is stale (lines of {', '.join(changed) or 'the header'}): run "
                  "scripts/update_results_index.py", file=sys.stderr)
            return 1
        return 0
    out.write_text(text)
    print(f"wrote {out}: {len(index)} directories")
    return 0


if __name__ == "__main__":
    sys.exit(main())

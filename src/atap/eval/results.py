"""Benchmark results: one JSON line per episode, appended atomically, read back tolerantly.

File layout of a results directory ``results/NAME/``::

    results.jsonl    one row per (task, seed, method, config hash[, objects hash]) — append-only
    runs.jsonl       one record per ``atap bench`` invocation (command, code commit, counts, wall time)
    episodes/        per-episode full JSON with the trace (``--artifacts``)

Row schema (``SCHEMA_VERSION`` 2; every key is always present, values may be null; version 1 rows
have no ``sim`` and their hash covers the ATAPConfig only):

=====================  ====================================================================
key                    "task/seed/method/config_hash[/objects_sha]" — the resume key
status                 "ok" | "error"
error                  null, or {"type", "message", "traceback" (last 2000 chars),
                       "where": "scene" | "episode" | "lost"}
task, seed, method     the episode's inputs (method = a METHODS id)
config                 the method's effective ATAPConfig (``to_dict()``)
sim                    the world: SimConfig (``to_dict()``: world, scene, execution)
config_hash            hash of config and sim together (``atap.eval.bench.study_hash``)
objects, objects_sha   the ``--objects`` YAML path and the sha1 of its content (null: built-in)
gs, fgs                grasp success / functional grasp success (false on error rows)
steps                  viewpoint adjustments after the initial view (null when no episode ran)
o_aff, o_aff_bin       initial affordance occlusion and its bin "low" | "moderate" | "high"
v_aff, v_aff_bin       view-space difficulty: share of reachable candidate views exposing the GT
                       affordance, and its bin "hard" | "moderate" | "easy" (``atap.eval.view_space``;
                       null in rows written before it)
failure_stage          null on FGS, else one of FAILURE_STAGES (null on error rows)
failure_reason         free text ("ok" on FGS)
affordance_visibility  GT affordance fraction seen in any view of the episode
affordance_precision   share of the predicted affordance points (the set the grasp was ranked
                       with) within 1 cm of the GT part; null when none was predicted
affordance_loose_ok    the loose criterion: predicted centroid or median within 2 cm
target_iou             target localisation: the first frame's target mask against the GT mask
                       (IoU; null for gt-grasp and rows written before it)
scene                  ``Scene.summary()`` (mode, attempt, n_clutter, rejections) and
                       ``view_space`` (v_aff's counts: candidates, reachable, exposing, V_ref*)
grasp, execution       the GraspDecision and the execution outcome as dicts
trace_summary          per planning step: t, decision, termination, H_t, r_t, n_feasible, view score
notes                  the session's fallbacks
artifact               relative path of the per-episode JSON (null without --artifacts)
timings                seconds: scene, v_aff, loop, execution, total (run_episode), episode (all), stage.*
runtime                executor, worker (host:pid), attempts, finished_at (UTC ISO), atap version
=====================  ====================================================================

``timings``, ``runtime`` and ``error.traceback`` are the only fields that may differ between two
runs of the same inputs on one machine (:func:`strip_nondeterministic`); everything else is a
function of them. Across machines (another CPU or BLAS build) floats may differ in their last bits,
and the physics of grasp execution can amplify that into other outcomes: compare rows from one
machine (``scripts/compare_results.py``).

Writing: the runner's parent process is the only writer. Each row is one ``write`` of one line,
then ``flush`` and ``os.fsync``; a process killed mid-write leaves at most a torn last line, which
:func:`read_results` skips (and the next writer starts on a fresh line).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

SCHEMA_VERSION = 2
RESULTS_FILE = "results.jsonl"
RUNS_FILE = "runs.jsonl"
EPISODES_DIR = "episodes"
NONDETERMINISTIC_FIELDS = ("timings", "runtime")  #: differ between runs of the same inputs


def row_key(task: str, seed: int, method: str, config_hash: str, objects_sha: str | None = None) -> str:
    """Resume key of an episode: "task/seed/method/config_hash" (+ "/objects_sha" with --objects)."""
    key = f"{task}/{int(seed)}/{method}/{config_hash}"
    return f"{key}/{objects_sha}" if objects_sha else key


def strip_nondeterministic(row: dict) -> dict:
    """The row without timings, runtime and an error's traceback text (file paths and source lines
    of the worker's install): equal for equal inputs whichever executor ran it."""
    out = {k: v for k, v in row.items() if k not in NONDETERMINISTIC_FIELDS}
    if isinstance(out.get("error"), dict):
        out["error"] = {k: v for k, v in out["error"].items() if k != "traceback"}
    return out


def dumps_row(row: dict) -> str:
    """Canonical one-line JSON of a row (sorted keys, no NaN: floats that are NaN become null)."""
    return json.dumps(_finite(row), sort_keys=True, separators=(",", ":"), allow_nan=False)


def _finite(x):
    if isinstance(x, float):
        return x if x == x and x not in (float("inf"), float("-inf")) else None
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if hasattr(x, "tolist"):          # numpy scalars / arrays
        return _finite(x.tolist())
    return x


@dataclass
class ResultsFile:
    """What :func:`read_results` found: rows by key (first complete row of a key wins)."""

    rows: dict[str, dict] = field(default_factory=dict)
    torn_lines: int = 0
    """Lines that were not a complete JSON row (a write cut by a kill); skipped."""
    duplicates: int = 0
    """Complete rows whose key was already seen (should be 0; reported, not used)."""

    def error_keys(self) -> set[str]:
        return {k for k, r in self.rows.items() if r.get("status") != "ok"}


def read_results(path: str | Path) -> ResultsFile:
    """Read a results.jsonl (missing file: empty). Torn / invalid lines are counted and skipped."""
    out = ResultsFile()
    path = Path(path)
    if not path.exists():
        return out
    with open(path, "rb") as f:
        for raw in f:
            line = raw.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                out.torn_lines += 1
                continue
            if not isinstance(row, dict) or "key" not in row or "status" not in row:
                out.torn_lines += 1
                continue
            if row["key"] in out.rows:
                out.duplicates += 1
                continue
            out.rows[row["key"]] = row
    return out


class ResultsWriter:
    """Append-only JSONL writer: one row = one write + flush + fsync (the parent is the only writer)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        needs_newline = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as f:
                f.seek(-1, os.SEEK_END)
                needs_newline = f.read(1) != b"\n"      # a torn last line: start on a fresh line
        self._f = open(self.path, "ab")
        if needs_newline:
            self._write(b"\n")

    def _write(self, data: bytes) -> None:
        self._f.write(data)
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, row: dict) -> None:
        self._write((dumps_row(row) + "\n").encode())

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> "ResultsWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def drop_rows(path: str | Path, keys: set[str]) -> int:
    """Rewrite results.jsonl without the rows of ``keys`` (atomic: temp file + fsync + rename).

    Used by ``--retry-errors`` so that a retried episode never has two rows. Returns rows dropped."""
    path = Path(path)
    if not keys or not path.exists():
        return 0
    res = read_results(path)
    kept = [r for k, r in res.rows.items() if k not in keys]
    tmp = path.with_suffix(".jsonl.tmp")
    with open(tmp, "wb") as f:
        for r in kept:
            f.write((dumps_row(r) + "\n").encode())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return len(res.rows) - len(kept)


def write_json_atomic(path: str | Path, obj) -> None:
    """Write JSON to ``path`` via a temp file and rename (readers never see half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(_finite(obj), f, sort_keys=True, indent=1, allow_nan=False)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def code_version() -> dict:
    """Which code ran: {"atap": package version, "commit": git HEAD of the checkout the imported atap
    lives in (None outside a git checkout, e.g. an installed wheel), "dirty": uncommitted changes there}.
    Rows are keyed by config hash only, so this is what tells two runs of one config apart."""
    import subprocess

    import atap

    root = Path(atap.__file__).resolve().parents[2]
    out = {"atap": getattr(atap, "__version__", None), "commit": None, "dirty": None}
    try:
        git = ["git", "-C", str(root)]
        out["commit"] = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                                       check=True).stdout.strip() or None
        status = subprocess.run(git + ["status", "--porcelain", "--untracked-files=no", "--", "src"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
        out["dirty"] = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def code_label(code: dict | None) -> str:
    """A run record's code as a table cell: short commit (+ " dirty"), "-" for records without one."""
    if not code or not code.get("commit"):
        return "-"
    return f"`{code['commit'][:7]}`" + (" dirty" if code.get("dirty") else "")


def append_run_record(out_dir: str | Path, record: dict) -> None:
    """Append one invocation record to runs.jsonl (same atomic-line rule as results)."""
    with ResultsWriter(Path(out_dir) / RUNS_FILE) as w:
        w.append(record)


def run_totals(runs: list[dict]) -> tuple[int, float]:
    """(episodes that ran, wall seconds) summed over invocation records (:func:`read_runs`)."""
    return (sum(int(r.get("ran") or 0) for r in runs), sum(float(r.get("wall_s") or 0.0) for r in runs))


def read_runs(out_dir: str | Path) -> list[dict]:
    """Invocation records of runs.jsonl (torn lines skipped)."""
    path = Path(out_dir) / RUNS_FILE
    out = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict):
                out.append(rec)
    return out

"""docs/results/README.md, the index of the results directories, is what scripts/update_results_index.py
writes from docs/results/index.yaml and the directories' files, and index.yaml covers every directory."""

from __future__ import annotations

import gzip
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "update_results_index.py"
PYTHON = ROOT / ".venv" / "bin" / "python"


def _tool():
    spec = importlib.util.spec_from_file_location("_update_results_index", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(*args) -> subprocess.CompletedProcess:
    python = PYTHON if PYTHON.exists() else Path(sys.executable)
    return subprocess.run([str(python), str(SCRIPT), *args], capture_output=True, text=True, cwd=ROOT)


def test_index_yaml_covers_every_results_directory():
    results = ROOT / "docs" / "results"
    index = yaml.safe_load((results / "index.yaml").read_text())
    dirs = {p.name for p in results.iterdir() if p.is_dir() and p.name != "archive" and not p.name.startswith(".")}
    assert dirs - set(index) == set(), "directories without an entry in docs/results/index.yaml"
    assert set(index) - dirs == set(), "index.yaml entries that name no directory"
    assert _tool().problems(results, index) == []


def test_results_index_is_up_to_date():
    done = _run("--check")
    assert done.returncode == 0, done.stderr + "\nrun scripts/update_results_index.py"


# ---------------------------------------------------------------------------------------- a fake tree
def _row(task: str, seed: int, fgs: bool) -> dict:
    return {"key": f"{task}/{seed}/atap/h", "status": "ok", "error": None, "task": task, "seed": seed,
            "method": "atap", "config": {}, "sim": {}, "config_hash": "h", "objects_sha": None,
            "gs": fgs, "fgs": fgs, "steps": 1}


def _study(d: Path, rows: list[dict], commit: str = "0123456789abcdef") -> None:
    d.mkdir(parents=True)
    (d / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    argv = {"command": "bench", "tasks": ["mug-pour", "knife-cut"], "seeds": sorted({r["seed"] for r in rows}),
            "split": None, "methods": ["atap"], "objects": None, "config": None, "set": ["planner.T=3"],
            "out": f"results/{d.name}"}
    run = {"argv": argv, "code": {"atap": "0.1.0", "commit": commit, "dirty": False},
           "started_at": "2026-01-02T03:04:05+00:00"}
    (d / "runs.jsonl").write_text(json.dumps(run) + "\n")


def _tree(root: Path, index: dict) -> Path:
    # mug-pour 2 of 2, knife-cut 0 of 1: Table I's average is the mean of the task rates, 50.0 (pooled: 66.7)
    _study(root / "a", [_row("mug-pour", 1400, True), _row("mug-pour", 1401, True), _row("knife-cut", 1400, False)])
    (root / "b").mkdir()
    (root / "b" / "notes.md").write_text("a diagnostic without rows\n")
    (root / "index.yaml").write_text(yaml.safe_dump(index))
    return root


def _entry(status="superseded", by=None) -> dict:
    return {"purpose": "what it was for", "status": status, "superseded_by": by}


def test_a_directory_without_an_entry_is_an_error(tmp_path):
    root = _tree(tmp_path, {"a": _entry("current")})
    done = _run("--root", str(root))
    assert done.returncode == 1
    assert "b/ has no entry in index.yaml" in done.stderr
    assert not (root / "README.md").exists()
    assert _run("--root", str(root), "--check").returncode == 1


def test_an_entry_without_a_directory_or_with_a_bad_field_is_an_error(tmp_path):
    root = _tree(tmp_path, {"a": _entry("current", by="b"), "b": _entry("obsolete"), "gone": _entry()})
    done = _run("--root", str(root))
    assert done.returncode == 1
    assert "'gone' names no directory" in done.stderr
    assert "'b': status 'obsolete'" in done.stderr
    assert "'a' is current but superseded_by 'b'" in done.stderr


def test_the_index_is_derived_from_the_files_and_checked(tmp_path):
    root = _tree(tmp_path, {"a": _entry("current"), "b": _entry(by="a")})
    assert _run("--root", str(root)).returncode == 0
    text = (root / "README.md").read_text()
    a_line = _tool()._line(text, "a")
    assert "`atap` 50.0 % FGS (n = 3)" in a_line
    assert "`test5` 1400–1401; mug-pour, knife-cut" in a_line
    assert "`0123456` | 2026-01-02" in a_line
    assert "`atap bench --tasks mug-pour,knife-cut --seeds 1400-1401 --methods atap --set planner.T=3 " \
           "--out results/a`" in a_line
    b_line = _tool()._line(text, "b")
    assert "no rows" in b_line and "superseded by [a](a/)" in b_line
    assert "2 directories: 1 current, 1 superseded." in text
    assert _run("--root", str(root), "--check").returncode == 0
    (root / "README.md").write_text(text.replace("50.0", "99.9"))
    assert _run("--root", str(root), "--check").returncode == 1


def test_unreadable_files_give_a_cell_not_a_crash(tmp_path):
    root = _tree(tmp_path, {"a": _entry(), "b": _entry()})
    (root / "b" / "results.jsonl.gz").write_bytes(b"not gzip")
    (root / "b" / "runs.jsonl").write_bytes(b"\xff\xfe")
    assert _run("--root", str(root)).returncode == 0
    b_line = _tool()._line((root / "README.md").read_text(), "b")
    assert b_line.count("unreadable (") >= 2


def test_rows_are_read_from_the_gzipped_file_too(tmp_path):
    tool = _tool()
    d = tmp_path / "g"
    d.mkdir()
    rows = [_row("mug-pour", 0, True), _row("mug-pour", 1, False)]
    (d / "results.jsonl.gz").write_bytes(gzip.compress("".join(json.dumps(r) + "\n" for r in rows).encode()))
    got, others = tool.rows_of(d, {0})
    assert [r["seed"] for r in got] == [0] and others == 1
    assert tool.headline_cell(got, others, d) == "`atap` 100.0 % FGS (n = 1); 1 row of seeds no run asked for left out"

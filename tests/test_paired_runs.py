"""scripts/paired_runs.py: two runs of one method compared scene by scene."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("_paired_runs", ROOT / "scripts" / "paired_runs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(task: str, seed: int, fgs: bool, steps: int, status: str = "ok") -> dict:
    return {"task": task, "seed": seed, "fgs": fgs, "steps": steps, "status": status}


def test_paired_table_counts_only_the_scenes_both_runs_finished():
    base = [_row("mug-pour", 0, True, 1), _row("mug-pour", 1, False, 2), _row("mug-pour", 2, True, 1),
            _row("knife-cut", 0, True, 3)]
    changed = [_row("mug-pour", 0, True, 2), _row("mug-pour", 1, True, 4), _row("mug-pour", 2, True, 1, "error"),
               _row("knife-cut", 0, False, 1)]
    lines = _tool().paired_table(base, changed, ("base", "changed"))
    by_task = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ") for line in lines[2:]}
    assert by_task["mug-pour"][1:7] == ["2", "1", "2", "0", "1", "1.00"]   # seed 2 errored in one run: left out
    assert by_task["mug-pour"][7:] == ["1.50", "3.00"]
    assert by_task["knife-cut"][1:6] == ["1", "1", "0", "1", "0"]
    assert by_task["all"][1:6] == ["3", "2", "2", "1", "1"]

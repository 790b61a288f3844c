"""benchmarks/bench_backend_cross.py: which scenes it pairs, and the table it prints (no simulation)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_backend_cross.py"
_spec = importlib.util.spec_from_file_location("bench_backend_cross", _PATH)
cross = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cross)


def _row(task, seed, backend, method="atap", grasp=True):
    g = {"T_base_grasp": np.eye(4).tolist(), "width": 0.03} if grasp else {"T_base_grasp": None}
    return {"task": task, "seed": seed, "method": method, "grasp": g, "sim": {"world": {"backend": backend}}}


def test_only_scenes_with_a_grasp_in_every_backend_are_paired():
    rows = [_row("mug-pour", 0, "pybullet"), _row("mug-pour", 0, "maniskill3"),
            _row("mug-pour", 1, "pybullet"), _row("mug-pour", 1, "maniskill3", grasp=False),
            _row("knife-cut", 0, "pybullet"), _row("knife-cut", 0, "maniskill3", method="recon-nbv")]
    scenes = cross.grasps_by_scene(rows, "atap")
    assert list(scenes) == [("mug-pour", 0)]
    assert set(scenes[("mug-pour", 0)]) == {"pybullet", "maniskill3"}
    T, width, _ = scenes[("mug-pour", 0)]["pybullet"]
    assert T.shape == (4, 4) and width == 0.03


def test_the_table_counts_fgs_per_planned_and_executed_backend(capsys):
    recs = [{"task": "mug-pour", "seed": 0, "method": "atap", "planned": p, "executed": e, "fgs": f}
            for p, e, f in [("a", "a", True), ("a", "b", False), ("b", "a", True), ("b", "b", True)]]
    cross.print_table(recs)
    out = capsys.readouterr().out
    assert "| a | 1/1 | 0/1 |" in out and "| b | 1/1 | 1/1 |" in out and "1 scenes" in out

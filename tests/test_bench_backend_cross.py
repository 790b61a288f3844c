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


def test_grip_points_count_only_what_lies_between_the_pads():
    width = 0.03
    pts = np.array([[0.0, 0.0, 0.0],            # between the pads
                    [0.0, 0.016, 0.0],          # beside a pad, within its closing margin
                    [0.0, 0.0, -0.02],          # deep between the fingers, behind the pads
                    [0.0, 0.0, 0.012],          # beyond the fingertips
                    [0.012, 0.0, 0.0],          # off the pads' width
                    [0.0, 0.03, 0.0]])          # outside the opening
    T = np.eye(4)
    assert cross.grip_points(pts, T, width) == 2
    T[:3, 3] = [0.0, 0.0, 0.02]                 # the grasp origin 2 cm further along z: only the point that lay
                                                # beyond the fingertips is between the pads now
    assert cross.grip_points(pts, T, width) == 1


def test_the_grip_summary_groups_grasps_by_where_they_held(capsys):
    recs = [{"task": "mug-pour", "seed": s, "method": "atap", "planned": "a", "executed": e, "fgs": f}
            for s, e, f in [(0, "a", True), (0, "b", True), (1, "a", False), (1, "b", True)]]
    grip = [{"task": "mug-pour", "seed": 0, "planned": "a", "grip_points": 900},
            {"task": "mug-pour", "seed": 1, "planned": "a", "grip_points": 80}]
    cross.print_grip(recs, grip)
    out = capsys.readouterr().out
    assert "| a, b | 1 | 900 |" in out and "| b | 1 | 80 |" in out

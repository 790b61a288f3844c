"""scripts/compare_results.py: row-by-row comparison of two results directories."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_results.py"


def _write(d: Path, rows: list[dict]) -> Path:
    d.mkdir()
    (d / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return d


def _row(backend: str | None, fgs: bool) -> dict:
    r = {"task": "mug-pour", "seed": 0, "method": "atap", "fgs": fgs, "config": {}, "timings": {"loop": 1.0}}
    if backend is not None:
        r["sim"] = {"world": {"backend": backend}}
    return r


def test_backend_filter_compares_one_backends_rows(tmp_path):
    """Two backends' rows share (task, seed, method); --backend keeps one backend's (rows without
    ``sim`` are PyBullet's), so each is compared with its own and a difference is reported."""
    base = _write(tmp_path / "base", [_row(None, True), _row("maniskill3", False)])
    head = _write(tmp_path / "head", [_row("pybullet", True), _row("maniskill3", True)])

    def run(*args):
        return subprocess.run([sys.executable, str(SCRIPT), str(base), str(head), *args], capture_output=True,
                              text=True)

    same = run("--backend", "pybullet")
    assert same.returncode == 0 and "1 of 1 rows identical" in same.stdout
    changed = run("--backend", "maniskill3")
    assert changed.returncode == 1 and "DIFF mug-pour/0/atap: .fgs: False != True" in changed.stdout


def test_where_keeps_the_rows_of_one_world(tmp_path):
    """A directory holding one method in two worlds: --where picks the world's rows on both sides (numbers by
    value), and a malformed condition is a usage error."""
    def row(sensor, noise, fgs):
        r = _row(None, fgs)
        r["sim"] = {"world": {"sensor": sensor, "noise_scale": noise}}
        return r
    base = _write(tmp_path / "base", [row("l515", 1.0, True), row("ideal", 1.0, False)])
    head = _write(tmp_path / "head", [row("l515", 1, True)])

    def run(*args):
        return subprocess.run([sys.executable, str(SCRIPT), str(base), str(head), *args], capture_output=True,
                              text=True)

    same = run("--where", "sim.world.sensor=l515", "--where", "sim.world.noise_scale=1.0")
    assert same.returncode == 0 and "1 of 1 rows identical" in same.stdout
    assert run("--where", "sim.world.sensor=ideal").returncode == 1          # base has it, head does not
    bad = run("--where", "sim.world.sensor")
    assert bad.returncode == 2 and "PATH=VALUE" in bad.stderr

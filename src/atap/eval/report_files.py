"""``atap report DIR``: every report file of a results directory, from its rows.

:mod:`atap.eval.report` writes the tables (Table I, occlusion bins, Table II, compute),
:mod:`atap.eval.failure_report` the failure flow, :mod:`atap.eval.curves` the robustness and
view-budget curves, :mod:`atap.eval.sensing_targets` the realistic-perception targets and
:mod:`atap.eval.study_cost` a full-size study's projected wall time.
"""

from __future__ import annotations

from pathlib import Path

from atap.errors import ConfigError
from atap.eval.curves import write_curves
from atap.eval.failure_report import write_failure_flow
from atap.eval.sensing_targets import write_sensing_targets
from atap.eval.study_cost import write_study_cost
from atap.eval.report import (RESULTS_FILE, load_rows, write_ablation, write_compute, write_occlusion,
                              write_table)


def write_report(results_dir: str | Path, seeds=None, methods=None) -> list[Path]:
    """Write every report file into ``results_dir`` (on the rows of ``seeds`` / ``methods`` when given)."""
    out = Path(results_dir)
    if not (out / RESULTS_FILE).exists():
        raise ConfigError(f"no {RESULTS_FILE} in {str(out)!r}; run `atap bench --out {out}` first")
    rows = load_rows(out, seeds, methods)
    if not rows:
        raise ConfigError(f"{out / RESULTS_FILE} holds no complete rows")
    written = []
    written += write_table(rows, out, results_dir)
    written += write_occlusion(rows, out, results_dir)
    written += write_ablation(rows, out, results_dir)
    written += write_failure_flow(rows, out, results_dir)
    written += write_compute(rows, out, results_dir)
    written += write_curves(rows, out, results_dir)
    written += write_sensing_targets(rows, out, results_dir)
    written += write_study_cost(rows, out, results_dir)
    return written

"""``study_cost.md``: what a study of a results directory's variants would take at full size, from its own runs.

The rate is the measured one of the directory's ``atap bench`` runs (``runs.jsonl``: episodes that ran over
wall seconds), so it holds everything those runs did: scene draws where the cache was cold, worker start-up,
the machine's load. A directory that runs a study's whole plan (every variant) on a sample of its scenes
therefore projects the study on the same machine and worker count; ``docs/results/test8_plan_dev`` does
this for ``test8``. A projection, not a measurement of the study itself: per-scene cost varies, so the
sample's size is printed beside it.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from atap.eval.report import _header, task_order, variant_order
from atap.eval.results import read_runs, run_totals

#: Scenes per task of the projected study: the size of the ``test8`` split (issue 33).
STUDY_SCENES_PER_TASK = 300


def write_study_cost(rows: list[dict], out: Path, results_dir, scenes_per_task: int = STUDY_SCENES_PER_TASK
                     ) -> list[Path]:
    """Write ``study_cost.md``: the runs' measured rate and the wall time of ``scenes_per_task`` scenes per
    task × the rows' variants at that rate. rows: the report's rows (``load_rows``)."""
    runs = read_runs(results_dir)
    ran, wall = run_totals(runs)
    workers = sorted({int(r["workers"]) for r in runs if r.get("workers")})
    variants, tasks = variant_order(rows), task_order(rows)
    sample = Counter(t for t, _ in {(r["task"], r["seed"]) for r in rows})
    planned = scenes_per_task * len(tasks) * len(variants)
    md = ["# Study cost\n"]
    if ran == 0 or wall <= 0:
        md.append("No timed `atap bench` run in runs.jsonl: nothing to project from.\n")
    else:
        rate = ran / wall
        episode_s = [r["timings"]["episode"] for r in rows
                     if r.get("status") == "ok" and (r.get("timings") or {}).get("episode") is not None]
        worker_h = (sum(episode_s) / len(episode_s)) * planned / 3600 if episode_s else float("nan")
        md += [f"At the runs' measured {60 * rate:.2f} episodes/min, these {len(variants)} variant(s) on "
               f"{scenes_per_task} scenes per task "
               f"({planned} episodes) take **≈ {planned / rate / 3600:.1f} h** of wall time with "
               f"{'/'.join(map(str, workers)) or '?'} worker(s); the mean episode's own time × {planned} "
               f"≈ {worker_h:.1f} worker-hours.\n"]
    md += ["## Sample\n", _header(rows, results_dir),
           f"{len(variants)} variant(s) on {sum(sample.values())} scene(s) "
           f"({', '.join(f'{t} {sample[t]}' for t in tasks)}): {ran} episodes in {wall:.0f} s of wall time over "
           f"{len(runs)} `atap bench` run(s)" + (f" = {60 * ran / wall:.2f} episodes/min.\n" if wall > 0 else ".\n")]
    p = out / "study_cost.md"
    p.write_text("\n".join(md))
    return [p]

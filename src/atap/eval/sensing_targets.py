"""``sensing_targets.md``: the realistic-perception issue's targets (issue 32), measured on a results directory.

Rows are sorted into worlds by three settings only: the sensor profile (``world.sensor``), its
``world.noise_scale`` and the method's ``mask_provider``. The *realistic default* is ``l515`` at noise
1 with ``geometric`` (perception-only) masks; the *ideal world* is the ``ideal`` sensor with ``sim``
(perfect) masks. A world that holds rows of several configs of one method (e.g. two planner budgets) is
ambiguous and its targets are not measured. The default-against-ideal comparison is paired on the
(task, seed) scenes both have; the time ratio is of the median loop + execution seconds of ``atap``
(the scene draw excluded: cached or not, it is not the method's time); compare it only on rows run on
one machine under the same load (``compute.md`` lists the runs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atap.eval.report import _header, _md_table, is_scene_error, task_order
from atap.eval.targets import Target, _missing, _pct

DEFAULT_WORLD = ("l515", 1.0, "geometric")
IDEAL_WORLD = ("ideal", 1.0, "sim")
IOU_OK = 0.5
HOW = ("Worlds are told apart by `world.sensor`, `world.noise_scale` and `mask_provider` only: the realistic "
       "default is `l515` at noise 1 with `geometric` masks, the ideal world `ideal` with `sim` masks. "
       "The default-against-ideal difference is paired on the scenes both have; the time ratio is of the "
       "median `atap` loop + execution seconds (the scene draw excluded).")


def world_of(row: dict) -> tuple[str, float, str]:
    """(sensor, noise_scale, mask_provider) of a row; rows from before the sensor models are ``ideal``."""
    w = (row.get("sim") or {}).get("world") or {}
    return (str(w.get("sensor", "ideal")), float(w.get("noise_scale", 1.0)),
            str((row.get("config") or {}).get("mask_provider", "sim")))


def _world_rows(rows: list[dict], method: str, world: tuple) -> list[dict] | None:
    """The ran rows of ``method`` on ``world`` (noise_scale ignored for the ideal sensor, which has none);
    None when they come from several configs (ambiguous) or there are none."""
    def match(r):
        s, n, m = world_of(r)
        return s == world[0] and m == world[2] and (s == "ideal" or n == world[1])
    sel = [r for r in rows if r["method"] == method and not is_scene_error(r) and match(r)]
    return sel if sel and len({r.get("config_hash") for r in sel}) == 1 else None


def _fgs(rows: list[dict]) -> float:
    return float(np.mean([bool(r.get("fgs")) for r in rows]))


def _time(rows: list[dict]) -> float:
    t = [r["timings"]["loop"] + r["timings"]["execution"] for r in rows
         if r.get("status") == "ok" and "loop" in (r.get("timings") or {})]
    return float(np.median(t)) if t else float("nan")


def sensing_targets(rows: list[dict]) -> list[Target]:
    """The issue's targets on ``rows``, in the issue's order."""
    out: list[Target] = []
    gt = _world_rows(rows, "gt-grasp", DEFAULT_WORLD)
    for task in task_order(rows):
        what, thr = f"`gt-grasp` FGS on {task} (realistic default)", "≥ 95 %"
        sel = [r for r in gt or [] if r["task"] == task]
        out.append(Target(what, f"{_pct(_fgs(sel))} (n = {len(sel)})", thr, _fgs(sel) >= 0.95) if sel
                   else _missing(what, thr, "gt-grasp"))
    atap = _world_rows(rows, "atap", DEFAULT_WORLD)
    ideal = _world_rows(rows, "atap", IDEAL_WORLD)
    noisy = _world_rows(rows, "atap", ("l515", 2.0, "geometric"))
    if atap:
        ious = [r["target_iou"] for r in atap if r.get("target_iou") is not None]
        share = float(np.mean([i >= IOU_OK for i in ious])) if ious else float("nan")
        out.append(Target("target localisation: first mask IoU ≥ 0.5 (`atap`, realistic default)",
                          f"{_pct(share)} (n = {len(ious)})", "≥ 95 % of episodes", bool(ious) and share >= 0.95))
        out.append(Target("`atap` average FGS (realistic default)", f"{_pct(_fgs(atap))} (n = {len(atap)})", "≥ 85 %",
                          _fgs(atap) >= 0.85))
    else:
        out.append(_missing("target localisation and `atap` FGS on the realistic default", "≥ 95 % / ≥ 85 %", "atap"))
    if atap and ideal:
        by = {(r["task"], r["seed"]): r for r in ideal}
        pairs = [(r, by[(r["task"], r["seed"])]) for r in atap if (r["task"], r["seed"]) in by]
        if pairs:
            a, b = _fgs([p[0] for p in pairs]), _fgs([p[1] for p in pairs])
            out.append(Target("`atap` realistic default − ideal world FGS (paired scenes)",
                              f"{100 * (a - b):+.1f} points ({_pct(a)} vs {_pct(b)}, n = {len(pairs)})",
                              "≥ −5 points", a - b >= -0.05))
        ratio = _time(atap) / _time(ideal)
        out.append(Target("`atap` median loop + execution, realistic default / ideal world",
                          f"{ratio:.2f}× ({_time(atap):.2f} s / {_time(ideal):.2f} s)", "≤ 1.5×", ratio <= 1.5))
    else:
        out.append(_missing("`atap` realistic default against the ideal world", "≥ −5 points, ≤ 1.5× time",
                            "atap on both worlds"))
    out.append(Target("`atap` average FGS at noise_scale 2", f"{_pct(_fgs(noisy))} (n = {len(noisy)})", "≥ 70 %",
                      _fgs(noisy) >= 0.70) if noisy else _missing("`atap` FGS at noise_scale 2", "≥ 70 %", "noise-2 atap"))
    return out


def write_sensing_targets(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """Write ``sensing_targets.md`` into ``out`` when the rows hold any realistic-default or ideal-world row."""
    if not any(world_of(r)[0] != "ideal" for r in rows):
        return []
    targets = sensing_targets(rows)
    mark = {True: "met", False: "**missed**", None: "not measured"}
    md = ["# Targets of the realistic-perception issue\n", _header(rows, results_dir),
          "The issue states its targets on seeds 0–99; these are measured on the rows of this directory "
          f"(the header above gives their number). {HOW}\n",
          _md_table(["target", "measured", "threshold", "verdict"],
                    [[t.what, t.measured, t.threshold, mark[t.met]] for t in targets]),
          f"\n{sum(t.met is True for t in targets)} of {sum(t.met is not None for t in targets)} measured "
          "targets met.\n"]
    p = out / "sensing_targets.md"
    p.write_text("\n".join(md))
    return [p]

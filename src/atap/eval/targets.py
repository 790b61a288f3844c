"""``targets.md``: the grasp-stage issue's targets (issue 10), each measured on a results directory.

Each target is (what, measured, threshold, met). A target whose methods are not in the rows is
listed as "not measured". Rates are the report's Table I rates (:func:`atap.eval.report.table_i`);
the high-occlusion comparison is paired on the scenes both methods have; the grasp-stage time is
the median over ``atap`` episodes of ``stage.grasp_generation + stage.grasp_ranking`` (ranking
includes the robot's feasibility checks). A scene-by-scene section pairs ``atap`` with the other
methods (:func:`paired_fgs`, exact McNemar test) and states the headroom ``recon-nbv`` leaves.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from scipy.stats import binomtest

from atap.eval.report import (BINS, _header, _md_table, _median, ablation_high_occlusion, is_scene_error, table_i,
                              task_order)

GRASP_STAGE_KEYS = ("stage.grasp_generation", "stage.grasp_ranking")
HOW = ("Rates are those of `table.md`; the high-occlusion comparison is paired on the scenes both methods have; "
       "the grasp-stage time is the median over `atap` episodes of grasp generation + ranking (ranking includes "
       "the robot's feasibility checks); the occlusion mix counts each task's scenes once.")


@dataclass(frozen=True)
class Target:
    """One target: ``met`` is None when the rows cannot measure it."""

    what: str
    measured: str
    threshold: str
    met: bool | None


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _missing(what: str, threshold: str, methods: str) -> Target:
    return Target(what, f"not measured (no {methods} rows)", threshold, None)


def grasp_stage_seconds(row: dict) -> float | None:
    """Grasp generation + ranking (with feasibility) seconds of one episode row, None when not timed."""
    t = row.get("timings") or {}
    if not any(k in t for k in GRASP_STAGE_KEYS):
        return None
    return float(sum(t.get(k, 0.0) for k in GRASP_STAGE_KEYS))


def occlusion_mix(rows: list[dict]) -> dict[str, dict[str, float]]:
    """task -> bin -> share of the task's scenes (unique seeds) in that initial-occlusion bin."""
    scenes = {(r["task"], r["seed"]): r["o_aff_bin"] for r in rows if r.get("o_aff_bin") and not is_scene_error(r)}
    out = {}
    for task in task_order(rows):
        bins = [b for (t, _), b in scenes.items() if t == task]
        out[task] = {b: bins.count(b) / len(bins) for b in BINS} if bins else {}
    return out


def scene_rejections(rows: list[dict]) -> dict[str, tuple[int, dict[str, int]]]:
    """task -> (scenes, {reason: rejected draws}) summed over the unique scenes of ``rows`` (each row's
    ``scene.rejected``: the draws the sampler threw away before the accepted one)."""
    scenes = {(r["task"], r["seed"]): (r.get("scene") or {}).get("rejected") or {}
              for r in rows if not is_scene_error(r)}
    out = {}
    for task in task_order(rows):
        counts: dict[str, int] = {}
        for (t, _), rej in scenes.items():
            if t == task:
                for k, v in rej.items():
                    counts[k] = counts.get(k, 0) + int(v)
        out[task] = (sum(t == task for t, _ in scenes), dict(sorted(counts.items())))
    return out


#: (method, compared with) pairs of the scene-by-scene section, when both are in the rows
#: ("atap-grasp-aware": rows of the runs before grasp-aware verification was on in ``atap``).
PAIRS = (("atap", "recon-nbv"), ("atap", "atap-single-hyp"), ("atap", "atap-observed-grasp"),
         ("atap", "atap-no-grasp-aware"), ("atap", "atap-grasp-aware"), ("atap", "oracle-nbv"))


@dataclass(frozen=True)
class Paired:
    """FGS of methods a and b on the n scenes (task, seed) both ran without error.

    p: two-sided exact McNemar p-value (binomial test on the discordant scenes, 1.0 when none).
    """

    a: str
    b: str
    n: int
    both: int
    a_only: int
    b_only: int
    p: float


def paired_fgs(rows: list[dict], a: str, b: str) -> Paired | None:
    """Scene-by-scene FGS of variants a and b (None when they share no scene)."""
    fgs = {v: {(r["task"], r["seed"]): bool(r.get("fgs")) for r in rows
               if r["variant"] == v and r.get("status") == "ok"} for v in (a, b)}
    common = sorted(set(fgs[a]) & set(fgs[b]))
    if not common:
        return None
    a_only = sum(fgs[a][k] and not fgs[b][k] for k in common)
    b_only = sum(fgs[b][k] and not fgs[a][k] for k in common)
    both = sum(fgs[a][k] and fgs[b][k] for k in common)
    p = binomtest(min(a_only, b_only), a_only + b_only, 0.5).pvalue if a_only + b_only else 1.0
    return Paired(a, b, len(common), both, a_only, b_only, float(p))


def paired_section(rows: list[dict]) -> list[str]:
    """Markdown lines: the PAIRS scene by scene, and how far above `recon-nbv` any method could get."""
    pairs = [p for a, b in PAIRS for p in [paired_fgs(rows, a, b)] if p is not None]
    if not pairs:
        return []
    body = [[f"`{p.a}` vs `{p.b}`", str(p.n), str(p.both), str(p.a_only), str(p.b_only),
             f"{100 * (p.a_only - p.b_only) / p.n:+.1f}", f"{p.p:.2f}"] for p in pairs]
    md = ["\n## Scene by scene\n",
          "FGS of two methods on the scenes both ran without error: the scenes only one of them solved decide "
          "the difference; p is the exact two-sided McNemar test on them (a small p: unlikely to be chance).\n",
          _md_table(["methods", "scenes", "both", "first only", "second only", "difference (points)", "p"], body)]
    recon = {e["variant"]: e for e in table_i(rows)}.get("recon-nbv")
    if recon:
        solved = recon["average"]["fgs"]
        md.append(f"\nHeadroom: `recon-nbv`'s average FGS is {_pct(solved)}, so no method can be more than "
                  f"{100 * (1 - solved):.1f} points above it on these scenes; +10 points needs {_pct(solved + 0.10)}.\n")
    return md


def issue_targets(rows: list[dict]) -> list[Target]:
    """The issue's targets on ``rows``, in the issue's order."""
    table = {e["variant"]: e for e in table_i(rows)}
    tasks = task_order(rows)
    out: list[Target] = []
    gt = table.get("gt-grasp")
    for task in tasks:
        what, thr = f"`gt-grasp` FGS on {task}", "≥ 95 %"
        out.append(Target(what, _pct(gt["tasks"][task]["fgs"]), thr, gt["tasks"][task]["fgs"] >= 0.95)
                   if gt and gt["tasks"][task]["n"] else _missing(what, thr, "gt-grasp"))
    orc = table.get("oracle-nbv")
    if orc:
        out.append(Target("`oracle-nbv` average FGS", _pct(orc["average"]["fgs"]), "≥ 85 %", orc["average"]["fgs"] >= 0.85))
        worst = min(tasks, key=lambda t: orc["tasks"][t]["fgs"])
        out.append(Target("`oracle-nbv` FGS on its worst task", f"{_pct(orc['tasks'][worst]['fgs'])} ({worst})", "≥ 75 %",
                          orc["tasks"][worst]["fgs"] >= 0.75))
    else:
        out.append(_missing("`oracle-nbv` FGS", "≥ 85 % average, ≥ 75 % per task", "oracle-nbv"))
    atap, recon = table.get("atap"), table.get("recon-nbv")
    if atap and recon:
        diff = atap["average"]["fgs"] - recon["average"]["fgs"]
        out.append(Target("`atap` − `recon-nbv` average FGS", f"{100 * diff:+.1f} points", "≥ +10 points", diff >= 0.10))
        ratio = atap["average"]["steps"] / recon["average"]["steps"] if recon["average"]["steps"] else float("nan")
        out.append(Target("`atap` Steps / `recon-nbv` Steps",
                          f"{ratio:.2f}× ({atap['average']['steps']:.2f} / {recon['average']['steps']:.2f})",
                          "≤ 0.6×", ratio <= 0.6))
    else:
        out.append(_missing("`atap` against `recon-nbv`", "+10 points FGS, ≤ 0.6× Steps", "atap and recon-nbv"))
    if atap:
        out.append(Target("`atap` average FGS", _pct(atap["average"]["fgs"]), "≥ 70 %", atap["average"]["fgs"] >= 0.70))
        worst = min(tasks, key=lambda t: atap["tasks"][t]["fgs"])
        out.append(Target("`atap` FGS on its worst task", f"{_pct(atap['tasks'][worst]['fgs'])} ({worst})", "≥ 60 %",
                          atap["tasks"][worst]["fgs"] >= 0.60))
    cells = {v: c for v, c in ablation_high_occlusion([r for r in rows if r["variant"] in ("atap", "atap-single-hyp")])[0]}
    if "atap" in cells and "atap-single-hyp" in cells and cells["atap"].n:
        a, s = cells["atap"], cells["atap-single-hyp"]
        out.append(Target("high occlusion: `atap` FGS against `atap-single-hyp` (paired scenes)",
                          f"{_pct(a.fgs_rate)} vs {_pct(s.fgs_rate)} (n = {a.n})", "atap higher", a.fgs_rate > s.fgs_rate))
    else:
        out.append(_missing("high occlusion: `atap` against `atap-single-hyp`", "atap higher", "paired high-occlusion"))
    secs = [s for r in rows if r["variant"] == "atap" and r.get("status") == "ok"
            for s in [grasp_stage_seconds(r)] if s is not None]
    out.append(Target("`atap` median grasp stage (generation + ranking with feasibility) per episode",
                      f"{_median(secs):.2f} s (n = {len(secs)})", "≤ 0.5 s", _median(secs) <= 0.5)
               if secs else _missing("`atap` grasp-stage time", "≤ 0.5 s", "timed atap"))
    for task, mix in occlusion_mix(rows).items():
        if mix:
            out.append(Target(f"occlusion mix on {task}: high / low share of scenes",
                              f"{_pct(mix['high'])} / {_pct(mix['low'])}", "≥ 25 % / ≥ 20 %",
                              mix["high"] >= 0.25 and mix["low"] >= 0.20))
    return out


def write_targets(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """Write ``targets.md`` into ``out``."""
    targets = issue_targets(rows)
    mark = {True: "met", False: "**missed**", None: "not measured"}
    body = [[t.what, t.measured, t.threshold, mark[t.met]] for t in targets]
    n_met = sum(t.met is True for t in targets)
    n_measured = sum(t.met is not None for t in targets)
    md = ["# Targets of the grasp-stage issue\n", _header(rows, results_dir),
          "The issue states its targets on seeds 0–99; these are measured on the rows of this directory "
          f"(the header above gives their number). {HOW}\n",
          _md_table(["target", "measured", "threshold", "verdict"], body),
          f"\n{n_met} of {n_measured} measured targets met.\n",
          *paired_section(rows),
          "## Scene rejections (what the world could not offer)\n",
          "Draws the scene sampler threw away before each accepted scene, by reason, summed over the scenes "
          "above. `gt_grasp_*`: no GT grasp gave GS and FGS in its trial executions, named by the first "
          "failure (a scene counts as solvable only when one does, in every trial of "
          "`scene.gt_trials`, and `gt-grasp` then executes that grasp); `no_affordance_grasp`: no GT grasp "
          "passed the planner's checks.\n",
          _md_table(["task", "scenes", "rejected draws by reason"],
                    [[t, str(n), ", ".join(f"{k} {v}" for k, v in c.items()) or "none"]
                     for t, (n, c) in scene_rejections(rows).items()])]
    p = out / "targets.md"
    p.write_text("\n".join(md))
    return [p]

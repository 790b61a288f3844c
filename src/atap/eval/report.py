"""``atap report results/NAME``: the paper's Sec. V tables and figure from a results.jsonl.

Writes into the results directory:

* ``table.md`` / ``table.csv`` — Table I layout: GS, FGS, Steps per task and their average, methods
  in rows, with the number of scenes (n) and a 95 % Wilson interval on FGS; the paper's Table I
  beside it for comparison;
* ``occlusion.md`` / ``occlusion.png`` — FGS and Steps per initial-occlusion bin (o_aff low / moderate /
  high), and ``view_space.md`` / ``.png`` per view-space bin (v_aff easy / moderate / hard) when the rows
  have v_aff;
* ``ablation_high_occlusion.md`` — Table II: atap vs atap-single-hyp (and atap-no-active) on the
  high-occlusion scenes (o_aff ≥ 0.6) that every compared method has;
* ``failure_flow.md`` — unsuccessful episodes by failure stage per method, affordance precision and
  target localisation (first-frame mask IoU);
* ``compute.md`` — median time per episode and per stage, episodes per minute;
* ``robustness.md`` / ``.png`` and ``budget.md`` / ``.png`` — FGS against ``world.noise_scale`` and
  ``planner.T`` per method, when the rows hold two values or more (:mod:`atap.eval.curves`).
* (``targets.md`` — the grasp-stage issue's targets — is written by :mod:`atap.eval.targets`.)

Counting rules (stated in every file):

* a row whose *scene* could not be built (``error.where == "scene"``) is not a scene: it is left out
  of every rate and listed under errors;
* a row whose episode raised or whose worker was lost after retries is a failed episode (GS = FGS
  = 0) and is counted in n and in the "errors" column;
* Steps is averaged over the episodes that ran (error rows have no steps);
* the Average columns are the mean of the per-task rates and steps (as the paper's Table I);
  their n is the total and their interval is Wilson's on the pooled counts.

Everything is sorted by method order / task order / key, never by completion order.
"""

from __future__ import annotations

import csv
import math
import statistics
from collections import Counter, defaultdict
from pathlib import Path
from typing import NamedTuple

from atap.eval.paper import PAPER_TABLE_I, PAPER_TABLE_II
from atap.eval.results import RESULTS_FILE, code_label, read_results, read_runs, run_totals

Z95 = 1.959963984540054
TASK_ORDER = ("mug-pour", "knife-cut", "scissors-cut")
METHOD_ORDER = ("fixed-view", "recon-nbv", "semantic-nbv", "atap-no-active", "atap-single-hyp", "atap",
                "atap-observed-grasp", "atap-no-grasp-aware", "atap-grasp-aware", "oracle-nbv", "gt-grasp", "random-nbv")
FAILURE_STAGES = ("target_localisation", "affordance_prediction", "grasp_selection", "grasp_execution")
STAGE_LABELS = {"target_localisation": "target localisation", "affordance_prediction": "affordance prediction",
                "grasp_selection": "grasp selection", "grasp_execution": "grasp execution"}
BINS = ("low", "moderate", "high")
ABLATION_METHODS = ("atap", "atap-single-hyp", "atap-no-active", "atap-observed-grasp", "atap-no-grasp-aware",
                    "atap-grasp-aware")      # atap-grasp-aware: rows from before grasp-aware verification was on in atap

RULES = ("Counting: rows whose scene could not be built are excluded (listed as scene errors); episodes that "
         "raised or lost their worker after retries count as failures (GS = FGS = 0) and are included in n and "
         "in *errors*; Steps is the mean over episodes that ran.")


# ---------------------------------------------------------------------------------------- statistics
def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of a proportion k/n as fractions; (nan, nan) for n = 0."""
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _pct(x: float) -> str:
    return "–" if x != x else f"{100.0 * x:.1f}"


def _num(x: float | None, nd: int = 2) -> str:
    return "–" if x is None or x != x else f"{x:.{nd}f}"


def _mean(xs) -> float:
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else float("nan")


def _median(xs) -> float:
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


class Cell:
    """Counts of one (method, task) or any group of rows."""

    def __init__(self, rows: list[dict]):
        scene_rows = [r for r in rows if not is_scene_error(r)]
        self.rows = scene_rows
        self.n = len(scene_rows)
        self.gs = sum(bool(r.get("gs")) for r in scene_rows)
        self.fgs = sum(bool(r.get("fgs")) for r in scene_rows)
        self.errors = sum(r.get("status") != "ok" for r in scene_rows)
        self.scene_errors = len(rows) - self.n
        self.steps = _mean(r.get("steps") for r in scene_rows)

    @property
    def gs_rate(self) -> float:
        return self.gs / self.n if self.n else float("nan")

    @property
    def fgs_rate(self) -> float:
        return self.fgs / self.n if self.n else float("nan")

    @property
    def fgs_ci(self) -> tuple[float, float]:
        return wilson(self.fgs, self.n)


def is_scene_error(row: dict) -> bool:
    return row.get("status") != "ok" and (row.get("error") or {}).get("where") == "scene"


# ---------------------------------------------------------------------------------------- loading
def load_rows(results_dir: str | Path, seeds=None, methods=None) -> list[dict]:
    """Rows of results_dir/results.jsonl (only those of ``seeds`` / ``methods`` when given) sorted by key,
    each with a "variant" label added: the method id, plus, when the file holds several configs of that
    method, the settings in which they differ (``atap [world.noise_scale=2]``; "@config_hash" when they
    differ in nothing else, e.g. the objects file)."""
    res = read_results(Path(results_dir) / RESULTS_FILE)
    rows = [dict(r) for _, r in sorted(res.rows.items())
            if (seeds is None or r["seed"] in seeds) and (methods is None or r["method"] in methods)]
    configs = defaultdict(dict)
    for r in rows:
        configs[r["method"]][(r.get("config_hash"), r.get("objects_sha"))] = _settings(r)
    labels = {m: _variant_labels(m, c) for m, c in configs.items() if len(c) > 1}
    for r in rows:
        r["variant"] = labels[r["method"]][(r.get("config_hash"), r.get("objects_sha"))] \
            if r["method"] in labels else r["method"]
    return rows


def _settings(row: dict) -> dict:
    """A row's settings flattened to "section.field" -> value (the method's config and the world's)."""
    flat = {}

    def walk(prefix: str, d) -> None:
        for k, v in d.items():
            if isinstance(v, dict) and v:
                walk(f"{prefix}{k}.", v)
            else:
                flat[f"{prefix}{k}"] = v
    walk("", row.get("config") or {})
    walk("", row.get("sim") or {})
    return flat


def _variant_labels(method: str, configs: dict) -> dict:
    """(config_hash, objects_sha) -> "method [field=value, ...]" naming the fields in which they differ."""
    keys = sorted({k for s in configs.values() for k in s})
    differ = [k for k in keys if len({repr(s.get(k)) for s in configs.values()}) > 1]
    out = {}
    for (h, sha), s in configs.items():
        what = ", ".join(f"{k}={s.get(k)}" for k in differ)
        out[(h, sha)] = f"{method} [{what}]" if what else f"{method} @{h}" + (f"/{sha}" if sha else "")
    return out


def _order(values, preferred) -> list:
    values = set(values)
    first = [p for p in preferred if p in values]
    return first + sorted(values - set(first))


def variant_order(rows: list[dict]) -> list[str]:
    base = {r["variant"]: r["method"] for r in rows}
    methods = _order(base.values(), METHOD_ORDER)
    return sorted(base, key=lambda v: (methods.index(base[v]), v))


def task_order(rows: list[dict]) -> list[str]:
    return _order((r["task"] for r in rows), TASK_ORDER)


def _group(rows, *fields) -> dict:
    out = defaultdict(list)
    for r in rows:
        out[tuple(r.get(f) for f in fields) if len(fields) > 1 else r.get(fields[0])].append(r)
    return out


def _header(rows: list[dict], results_dir) -> str:
    n_ok = sum(r.get("status") == "ok" for r in rows)
    hashes = sorted({r.get("config_hash") for r in rows})
    seeds = sorted({r["seed"] for r in rows})
    span = f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) else f"{len(seeds)} distinct"
    return (f"results: `{results_dir}` — {len(rows)} rows ({n_ok} ok, {len(rows) - n_ok} error), seeds {span}; "
            f"config hash(es): {', '.join(f'`{h}`' for h in hashes)}\n")


def _md_table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------- Table I
def table_i(rows: list[dict]) -> list[dict]:
    """Per variant: per task and "average" dicts of n, gs, fgs, fgs_ci, steps, errors (rates as fractions)."""
    tasks = task_order(rows)
    by = _group(rows, "variant", "task")
    out = []
    for v in variant_order(rows):
        entry = {"variant": v, "tasks": {}}
        cells = []
        for t in tasks:
            c = Cell(by.get((v, t), []))
            cells.append(c)
            entry["tasks"][t] = {"n": c.n, "gs": c.gs_rate, "fgs": c.fgs_rate, "fgs_k": c.fgs, "fgs_ci": c.fgs_ci,
                                 "steps": c.steps, "errors": c.errors, "scene_errors": c.scene_errors}
        present = [c for c in cells if c.n]
        k, n = sum(c.fgs for c in present), sum(c.n for c in present)
        entry["average"] = {"n": n, "gs": _mean(c.gs_rate for c in present), "fgs": _mean(c.fgs_rate for c in present),
                            "fgs_k": k, "fgs_ci": wilson(k, n), "steps": _mean(c.steps for c in present),
                            "errors": sum(c.errors for c in cells), "scene_errors": sum(c.scene_errors for c in cells)}
        out.append(entry)
    return out


def write_table(rows: list[dict], out: Path, results_dir) -> list[Path]:
    tasks = task_order(rows)
    table = table_i(rows)
    cols = tasks + ["average"]
    header = ["Method"]
    for t in cols:
        name = "Average" if t == "average" else t
        header += [f"{name} GS", f"{name} FGS [95% CI]", f"{name} Steps", f"{name} n"]
    header += ["errors"]
    body = []
    for e in table:
        line = [f"`{e['variant']}`"]
        for t in cols:
            c = e["tasks"][t] if t != "average" else e["average"]
            lo, hi = c["fgs_ci"]
            line += [_pct(c["gs"]), f"{_pct(c['fgs'])} [{_pct(lo)}, {_pct(hi)}]", _num(c["steps"]), str(c["n"])]
        a = e["average"]
        line.append(str(a["errors"]) + (f" (+{a['scene_errors']} scene)" if a["scene_errors"] else ""))
        body.append(line)
    md = ["# Simulation results (Table I layout)\n", _header(rows, results_dir),
          "GS / FGS in %, FGS with its 95% Wilson interval; Steps = mean viewpoint adjustments after the initial "
          "view; n = scenes. Average = mean of the per-task values (n total, interval on the pooled counts).\n",
          RULES + "\n", _md_table(header, body)]
    md.append(_errors_section(rows))
    md.append(_paper_table(tasks))
    p_md = out / "table.md"
    p_md.write_text("\n".join(md))

    p_csv = out / "table.csv"
    with open(p_csv, "w", newline="") as f:
        w = csv.writer(f)
        head = ["method"]
        for t in cols:
            head += [f"{t}_{k}" for k in ("n", "gs", "fgs", "fgs_ci_low", "fgs_ci_high", "steps", "errors", "scene_errors")]
        w.writerow(head)
        for e in table:
            line = [e["variant"]]
            for t in cols:
                c = e["tasks"][t] if t != "average" else e["average"]
                lo, hi = c["fgs_ci"]
                line += [c["n"], _csvnum(100 * c["gs"]), _csvnum(100 * c["fgs"]), _csvnum(100 * lo), _csvnum(100 * hi),
                         _csvnum(c["steps"], 3), c["errors"], c["scene_errors"]]
            w.writerow(line)
    return [p_md, p_csv]


def _csvnum(x: float, nd: int = 2) -> str:
    return "" if x != x else f"{x:.{nd}f}"


def _errors_section(rows: list[dict]) -> str:
    errs = [r for r in rows if r.get("status") != "ok"]
    if not errs:
        return "Errors: none.\n"
    counts = Counter(((r.get("error") or {}).get("where", "?"), (r.get("error") or {}).get("type", "?"), r["variant"])
                     for r in errs)
    body = [[w, t, f"`{v}`", str(n)] for (w, t, v), n in sorted(counts.items())]
    first = {}
    for r in errs:
        e = r.get("error") or {}
        first.setdefault((e.get("where"), e.get("type")), (r["key"], str(e.get("message", ""))[:160]))
    ex = "\n".join(f"- {w} / {t}: e.g. `{k}`: {m}" for (w, t), (k, m) in sorted(first.items(), key=str))
    return f"## Errors ({len(errs)} rows)\n\n" + _md_table(["where", "type", "method", "rows"], body) + "\n" + ex + "\n"


def _paper_table(tasks: list[str]) -> str:
    cols = [t for t in TASK_ORDER if t in tasks] or list(TASK_ORDER)
    header = ["Paper method (our id)"] + [f"{t} GS / FGS / Steps" for t in cols] + ["Average GS / FGS / Steps"]
    body = []
    for mid, (name, vals) in PAPER_TABLE_I.items():
        body.append([f"{name} (`{mid}`)"] + [" / ".join(f"{x:g}" for x in vals[t]) for t in cols + ["average"]])
    return ("## The paper's Table I, for comparison\n\nManiSkill3, 100 scenes per task, GPT-4o / Grounding DINO + "
            "SAM2 / SAM 3D / GEAL / AnyGrasp (our simulator and substitutes differ; see docs).\n\n"
            + _md_table(header, body))


# ---------------------------------------------------------------------------------------- occlusion
class BinMeasure(NamedTuple):
    """A per-scene difficulty measure of the rows and the report file it is broken down in."""

    field: str          #: the row's bin field, e.g. "o_aff_bin"
    bins: tuple         #: bin names, easiest first
    stem: str           #: report file stem (``.md`` / ``.png``)
    title: str
    definition: str


BIN_MEASURES = (
    BinMeasure("o_aff_bin", BINS, "occlusion", "FGS by initial affordance occlusion",
               "Bins of o_aff = 1 − V_full / V_ref (initial view): low [0, 0.3), moderate [0.3, 0.6), high [0.6, 1]."),
    BinMeasure("v_aff_bin", ("easy", "moderate", "hard"), "view_space", "FGS by view-space difficulty",
               "Bins of v_aff, the share of the reachable candidate views from which at least half of the GT "
               "affordance points that one view can see are visible (`atap.eval.view_space`): easy [0.4, 1], "
               "moderate [0.15, 0.4), hard [0, 0.15). Rows written before v_aff have none and are left out."),
)


def occlusion_table(rows: list[dict], measure: BinMeasure = BIN_MEASURES[0]) -> dict:
    """variant -> bin -> Cell (rows with a known bin of ``measure``)."""
    by = _group([r for r in rows if r.get(measure.field)], "variant", measure.field)
    return {v: {b: Cell(by.get((v, b), [])) for b in measure.bins} for v in variant_order(rows)}


def write_occlusion(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """occlusion.md / .png (o_aff bins) and, when the rows have v_aff, view_space.md / .png."""
    written = []
    for m in BIN_MEASURES:
        if any(r.get(m.field) for r in rows):
            written += _write_bins(rows, out, results_dir, m)
    return written


def _write_bins(rows: list[dict], out: Path, results_dir, measure: BinMeasure) -> list[Path]:
    table, bins = occlusion_table(rows, measure), measure.bins
    scenes = {b: len({(r["task"], r["seed"]) for r in rows if r.get(measure.field) == b}) for b in bins}
    header = ["Method"] + [f"{b} (FGS %, k/n, Steps)" for b in bins]
    body = [[f"`{v}`"] + [f"{_pct(c.fgs_rate)} ({c.fgs}/{c.n}), {_num(c.steps)}" for c in (cells[b] for b in bins)]
            for v, cells in table.items()]
    md = [f"# {measure.title}\n", _header(rows, results_dir),
          f"{measure.definition} Scenes per bin: {', '.join(f'{b} {scenes[b]}' for b in bins)}. "
          "Steps: mean viewpoint adjustments.\n", RULES + "\n", _md_table(header, body)]
    p_md = out / f"{measure.stem}.md"
    p_md.write_text("\n".join(md))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = list(table)
    fig, ax = plt.subplots(figsize=(max(5.0, 2.0 + 0.6 * len(variants)), 3.6), dpi=120)
    width = 0.8 / max(len(variants), 1)
    for i, v in enumerate(variants):
        xs, ys, lo, hi = [], [], [], []
        for j, b in enumerate(bins):
            c = table[v][b]
            if not c.n:
                continue
            l, h = c.fgs_ci
            xs.append(j - 0.4 + (i + 0.5) * width)
            ys.append(100 * c.fgs_rate)
            lo.append(max(0.0, 100 * (c.fgs_rate - l)))     # Wilson bounds at 0 % / 100 % can round past the rate
            hi.append(max(0.0, 100 * (h - c.fgs_rate)))
        ax.bar(xs, ys, width=width * 0.95, label=v, yerr=[lo, hi], capsize=2, error_kw={"lw": 0.8})
    ax.set_xticks(range(len(bins)), [f"{b}\n({scenes[b]} scenes)" for b in bins])
    ax.set_ylabel("FGS (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{measure.title} (95% Wilson CI)", fontsize=9)
    ax.legend(fontsize=7, ncol=min(4, max(len(variants), 1)), frameon=False, loc="upper center",
              bbox_to_anchor=(0.5, -0.2))
    p_png = out / f"{measure.stem}.png"
    fig.savefig(p_png, bbox_inches="tight")
    plt.close(fig)
    return [p_md, p_png]


# ---------------------------------------------------------------------------------------- Table II
def ablation_high_occlusion(rows: list[dict]) -> tuple[list[tuple[str, Cell]], set]:
    """(variant, Cell) for atap / atap-single-hyp / atap-no-active on the high-o_aff scenes that all of
    the present compared variants have (paired), and that scene set."""
    variants = [v for v in variant_order(rows) if any(r["variant"] == v and r["method"] in ABLATION_METHODS
                                                      for r in rows)]
    high = [r for r in rows if r.get("o_aff_bin") == "high" and not is_scene_error(r) and r["variant"] in variants]
    by_v = _group(high, "variant")
    sets = [{(r["task"], r["seed"]) for r in by_v.get(v, [])} for v in variants]
    common = set.intersection(*sets) if sets else set()
    return [(v, Cell([r for r in by_v.get(v, []) if (r["task"], r["seed"]) in common])) for v in variants], common


def write_ablation(rows: list[dict], out: Path, results_dir) -> list[Path]:
    cells, common = ablation_high_occlusion(rows)
    per_task = Counter(t for t, _ in common)
    body = []
    for v, c in cells:
        lo, hi = c.fgs_ci
        body.append([f"`{v}`", f"{_pct(c.fgs_rate)}", f"[{_pct(lo)}, {_pct(hi)}]", _num(c.steps), str(c.n),
                     str(c.errors)])
    paper = "; ".join(f"`{m}` {f:.2f}% / {s:.2f} steps" for m, (f, s) in PAPER_TABLE_II.items())
    md = ["# Multi-hypothesis ablation on high-occlusion scenes (Table II layout)\n", _header(rows, results_dir),
          f"Scenes with initial o_aff ≥ 0.6 that every compared method ran: {len(common)} "
          f"({', '.join(f'{t} {per_task[t]}' for t in _order(per_task, TASK_ORDER)) or 'none'}).\n",
          RULES + "\n",
          _md_table(["Method", "FGS %", "95% CI", "Steps", "n", "errors"], body) if cells else
          "No rows of atap / atap-single-hyp / atap-no-active.\n",
          f"\nPaper (Table II, 85 scenes, ManiSkill3): {paper}.\n"]
    p = out / "ablation_high_occlusion.md"
    p.write_text("\n".join(md))
    return [p]


# ---------------------------------------------------------------------------------------- compute

def write_compute(rows: list[dict], out: Path, results_dir) -> list[Path]:
    timed = [r for r in rows if (r.get("timings") or {}).get("episode") is not None]
    ran = [r for r in timed if r.get("status") == "ok"]
    err_timed = [r for r in timed if r.get("status") != "ok"]
    stages = sorted({k for r in ran for k in r["timings"] if k.startswith("stage.")})
    header = ["Method", "episodes", "median episode s", "mean episode s", "median scene s", "median loop s",
              "median execution s"] + [f"median {s[6:]} s" for s in stages] + ["episodes/min per worker"]
    body = []
    total_mean = 0.0
    by_v = _group(ran, "variant")
    for v in variant_order(rows):
        rs = by_v.get(v, [])
        t = lambda k: [r["timings"].get(k) for r in rs]  # noqa: E731
        mean_ep = _mean(t("episode"))
        if mean_ep == mean_ep:
            total_mean += mean_ep
        body.append([f"`{v}`", str(len(rs)), _num(_median(t("episode"))), _num(mean_ep), _num(_median(t("scene"))),
                     _num(_median(t("loop"))), _num(_median(t("execution")))] + [_num(_median(t(s)), 3) for s in stages]
                    + [_num(60.0 / mean_ep if mean_ep and mean_ep == mean_ep else float("nan"), 1)])
    runs = read_runs(results_dir)
    rbody = [[str(r.get("started_at")), code_label(r.get("code")), str(r.get("executor")), str(r.get("workers")),
              str(r.get("ran")), str(r.get("skipped")), _num(r.get("wall_s"), 1), _num(r.get("episodes_per_min"), 2),
              "yes" if r.get("complete") else "no"] for r in runs]
    total_ran, total_wall = run_totals(runs)
    n_methods = len(variant_order(rows))
    md = ["# Compute\n", _header(rows, results_dir),
          "Per-episode wall times measured inside the worker (seconds): scene = sample_scene, loop = the "
          "perception/planning loop, execution = simulated grasp, stage.* = the planner's stage timers summed "
          "over the episode's steps. Only episodes that ran (status ok) are in the table; error rows are "
          "summed below.\n",
          _md_table(header, body),
          f"\nError rows with timings: {len(err_timed)}, {sum(r['timings']['episode'] for r in err_timed):.1f} s of "
          "worker time (last attempt only; e.g. scene sampling that found no valid scene).\n",
          "\n## Runs (runs.jsonl: one line per `atap bench` invocation)\n",
          _md_table(["started (UTC)", "code", "executor", "workers", "ran", "skipped", "wall s", "episodes/min", "complete"],
                    rbody) if rbody else "No runs.jsonl records.\n",
          f"\nAll runs: {total_ran} episodes in {total_wall:.0f} s wall"
          + (f" = {60.0 * total_ran / total_wall:.2f} episodes/min.\n" if total_wall > 0 else ".\n"),
          f"Worker time for 300 scenes × these {n_methods} methods ≈ {300 * total_mean / 3600:.2f} h "
          "(divide by the number of workers for the wall time).\n"]
    p = out / "compute.md"
    p.write_text("\n".join(md))
    return [p]

"""Robustness and budget curves: FGS against a numeric setting of the rows, per method.

``atap report DIR`` writes, when the rows hold at least two values of the setting for some method:

* ``robustness.md`` / ``robustness.png`` — FGS against ``world.noise_scale``, one line per method (and
  per sensor profile when the curve's rows hold several); rows of the ``ideal`` sensor are a separate
  per-method reference (a column, a dashed line), never a point of the curve;
* ``budget.md`` / ``budget.png`` — FGS against the view budget ``planner.T``, with the area under each
  method's curve (:func:`curve_auc`).

A point groups the rows of one method id (not variant: the setting is what tells the variants apart)
and one x value, and counts them as the rest of the report does (:class:`~atap.eval.report.Cell`):
scene-error rows are left out, episode errors are failures (FGS = 0, in n).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Callable, NamedTuple

from atap.eval.report import METHOD_ORDER, RULES, Cell, _header, _md_table, _order, _pct

ROBUSTNESS_CMD = ("`atap bench --split dev --methods atap,recon-nbv,gt-grasp --set world.noise_scale=X --out DIR` "
                  "for X in 0, 0.5, 1, 2 (into the same DIR; rows of different configs coexist), the reference "
                  "with `--set world.sensor=ideal`, then `atap report DIR`")
BUDGET_CMD = ("`atap bench --split dev --methods atap,recon-nbv,oracle-nbv --budgets 0,1,2,3,5 --out DIR`, then "
              "`atap report DIR`")


class CurvePoint(NamedTuple):
    """One point of a curve: x, n scenes, FGS rate and its 95 % Wilson interval (fractions in [0, 1])."""

    x: float
    n: int
    fgs: float
    lo: float
    hi: float


def curve_points(rows: list[dict], value_of: Callable[[dict], float | None]) -> dict[str, list[CurvePoint]]:
    """method id -> [CurvePoint(x, n, fgs_rate, wilson_lo, wilson_hi)] sorted by x, over the rows whose
    ``value_of(row)`` is not None; methods in report order; an x with no scene (only scene errors) is
    left out."""
    groups = defaultdict(list)
    for r in rows:
        x = value_of(r)
        if x is not None:
            groups[(r["method"], float(x))].append(r)
    out = defaultdict(list)
    for (m, x), rs in sorted(groups.items(), key=lambda kv: kv[0]):
        c = Cell(rs)
        if c.n:
            out[m].append(CurvePoint(x, c.n, c.fgs_rate, *c.fgs_ci))
    return {m: out[m] for m in _order(out, METHOD_ORDER)}


def curve_auc(points: list[CurvePoint]) -> float | None:
    """Area under FGS(x) by the trapezoid rule over the x values present, divided by their range
    (x_max − x_min): the mean FGS over that range, a fraction in [0, 1]; None with fewer than 2 points."""
    if len(points) < 2:
        return None
    area = sum((b.x - a.x) * (a.fgs + b.fgs) / 2 for a, b in zip(points, points[1:]))
    return area / (points[-1].x - points[0].x)


def _world(row: dict) -> dict:
    return (row.get("sim") or {}).get("world") or {}


def noise_scale_of(row: dict) -> float | None:
    """x of the robustness curve: ``sim.world.noise_scale``; None for ideal-sensor rows (the reference)
    and for rows without the field."""
    w = _world(row)
    return None if w.get("sensor") == "ideal" else w.get("noise_scale")


def planner_T_of(row: dict) -> float | None:
    """x of the budget curve: ``config.planner.T``; None when the row's config has no planner."""
    return ((row.get("config") or {}).get("planner") or {}).get("T")


# ---------------------------------------------------------------------------------------- writing
def _sensor(row: dict) -> str:
    return str(_world(row).get("sensor"))


def _cell(p: CurvePoint | Cell | None) -> str:
    """"FGS % [lo, hi], n=N" of a point or a Cell; "–" for None."""
    if p is None:
        return "–"
    rate, (lo, hi) = (p.fgs, (p.lo, p.hi)) if isinstance(p, CurvePoint) else (p.fgs_rate, p.fgs_ci)
    return f"{_pct(rate)} [{_pct(lo)}, {_pct(hi)}], n={p.n}"


def _pooled_note(rows: list[dict], key_of: Callable[[dict], tuple | None]) -> str:
    """A line naming the points whose rows come from more than one config (so differ in more than x)."""
    configs = defaultdict(set)
    for r in rows:
        k = key_of(r)
        if k is not None:
            configs[k].add((r.get("config_hash"), r.get("objects_sha")))
    pooled = [f"`{k[0]}` at {' / '.join(str(v) for v in k[1:])} ({len(c)} configs)"
              for k, c in sorted(configs.items(), key=str) if len(c) > 1]
    return ("Points pooling rows of several configs (they differ in more than x): " + "; ".join(pooled) + ".\n"
            if pooled else "Each point holds the rows of one config.\n")


def _plot(path: Path, series: dict[str, tuple[str, list[CurvePoint]]], refs: dict[str, Cell], xlabel: str,
          title: str) -> None:
    """series: label -> (method id, points), error bars = the Wilson interval, each series shifted by a
    little along x so that bars at one x do not hide each other; refs: method id -> Cell, a dashed
    horizontal line in the method's colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = _order({m for m, _ in series.values()} | set(refs), METHOD_ORDER)
    colour = {m: f"C{i % 10}" for i, m in enumerate(methods)}
    xs = sorted({p.x for _, pts in series.values() for p in pts})
    shift = 0.012 * ((xs[-1] - xs[0]) or 1.0)
    seen = defaultdict(int)
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=120)
    for i, (label, (m, pts)) in enumerate(series.items()):
        dx = (i - (len(series) - 1) / 2) * shift
        ys = [100 * p.fgs for p in pts]
        yerr = [[max(0.0, y - 100 * p.lo) for y, p in zip(ys, pts)],       # Wilson bounds at 0 / 100 %
                [max(0.0, 100 * p.hi - y) for y, p in zip(ys, pts)]]       # can round past the rate
        ax.errorbar([p.x + dx for p in pts], ys, yerr=yerr, marker="osD^v"[seen[m] % 5], capsize=3, lw=1.2,
                    color=colour[m], label=label)
        seen[m] += 1
    for m, c in refs.items():
        ax.axhline(100 * c.fgs_rate, ls="--", lw=1.0, color=colour[m], label=f"{m}: ideal sensor")
    ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("FGS (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title + " (95% Wilson CI)", fontsize=9)
    ax.legend(fontsize=7, ncol=2, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def write_robustness(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """robustness.md / .png when some method has ≥ 2 noise scales; [] otherwise."""
    curve_rows = [r for r in rows if noise_scale_of(r) is not None]
    sensors = sorted({_sensor(r) for r in curve_rows})
    by_method = defaultdict(dict)                     # method -> sensor -> points
    for s in sensors:
        for m, pts in curve_points([r for r in curve_rows if _sensor(r) == s], noise_scale_of).items():
            by_method[m][s] = pts
    if not any(len(pts) >= 2 for per in by_method.values() for pts in per.values()):
        return []
    ideal = defaultdict(list)
    for r in rows:
        if _world(r).get("sensor") == "ideal":
            ideal[r["method"]].append(r)
    refs = {m: Cell(ideal[m]) for m in _order(ideal, METHOD_ORDER)}
    refs = {m: c for m, c in refs.items() if c.n}
    series = {(m if len(sensors) == 1 else f"{m} ({s})"): (m, pts)
              for m in _order(by_method, METHOD_ORDER) for s, pts in by_method[m].items()}
    xs = sorted({p.x for _, pts in series.values() for p in pts})
    body = [[f"`{label}`"] + [_cell(next((p for p in pts if p.x == x), None)) for x in xs] + [_cell(refs.get(m))]
            for label, (m, pts) in series.items()]
    body += [[f"`{m}`"] + ["–"] * len(xs) + [_cell(c)] for m, c in refs.items() if m not in by_method]
    md = ["# FGS against sensor noise (robustness)\n", _header(rows, results_dir),
          f"Rows from {ROBUSTNESS_CMD}.\n",
          "FGS in % with its 95% Wilson interval and n (scenes), per method and `world.noise_scale` (it "
          "multiplies the sensor profile's stochastic artefacts: depth noise, flying / dropped pixels, RGB "
          "noise; 0 leaves only its deterministic ones). Rows of the `ideal` sensor (exact depth and colour) "
          "are the reference column, not a point at 0. A point holds the rows of one method id, whatever "
          f"their variant (`@config_hash`) in the other tables. Sensor profile(s) of the curve: "
          f"{', '.join(sensors)}.\n",
          RULES + "\n", _pooled_note(curve_rows, lambda r: (r["method"], _sensor(r), noise_scale_of(r))),
          _md_table(["Method"] + [f"noise_scale {x:g}" for x in xs] + ["ideal sensor"], body)]
    p_md, p_png = out / "robustness.md", out / "robustness.png"
    p_md.write_text("\n".join(md))
    _plot(p_png, series, refs, "world.noise_scale", "FGS against sensor noise")
    return [p_md, p_png]


def write_budget(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """budget.md / .png when some method has ≥ 2 view budgets T; [] otherwise."""
    curves = curve_points(rows, planner_T_of)
    if not any(len(pts) >= 2 for pts in curves.values()):
        return []
    xs = sorted({p.x for pts in curves.values() for p in pts})
    auc = {m: "–" if (a := curve_auc(pts)) is None else _pct(a) for m, pts in curves.items()}
    body = [[f"`{m}`"] + [_cell(next((p for p in pts if p.x == x), None)) for x in xs]
            + [auc[m], f"{pts[0].x:g}–{pts[-1].x:g}"] for m, pts in curves.items()]
    md = ["# FGS against the view budget\n", _header(rows, results_dir),
          f"Rows from {BUDGET_CMD}.\n",
          "FGS in % with its 95% Wilson interval and n (scenes), per method and view budget `planner.T` (the "
          "most viewpoint adjustments after the initial view). AUC: the trapezoid area under the method's "
          "FGS-vs-T curve over the T values it has, divided by their range (T max − T min), i.e. its mean "
          "FGS over that range, in %; compare AUCs over equal T ranges only. A point holds the rows of one "
          "method id, whatever their variant (`@config_hash`) in the other tables.\n",
          RULES + "\n",
          _pooled_note(rows, lambda r: None if planner_T_of(r) is None else (r["method"], planner_T_of(r))),
          _md_table(["Method"] + [f"T = {x:g}" for x in xs] + ["AUC (mean FGS %)", "T range"], body)]
    p_md, p_png = out / "budget.md", out / "budget.png"
    p_md.write_text("\n".join(md))
    _plot(p_png, {f"{m} (AUC {auc[m]})": (m, pts) for m, pts in curves.items()}, {}, "view budget T (planner.T)",
          "FGS against the view budget")
    return [p_md, p_png]


def write_curves(rows: list[dict], out: Path, results_dir) -> list[Path]:
    """The robustness and budget files that apply to ``rows`` (see the module docstring)."""
    return write_robustness(rows, out, results_dir) + write_budget(rows, out, results_dir)

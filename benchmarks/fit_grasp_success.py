"""Fit the grasp-success model (:mod:`atap.grasping.success_model`) on executed dev grasps, and say
whether its ranking would pick grasps that hold more often than today's.

Run: .venv/bin/python benchmarks/fit_grasp_success.py ROWS.jsonl[.gz] [ROWS2 ...] --out MODEL.json \
        [--eval HELDOUT.jsonl ...] [--l2 1.0] [--md REPORT.md]

ROWS are ``benchmarks/bench_grasp_outcomes.py`` rows (dev seeds only: each is one executed candidate,
its generator terms and its physics outcome, FGS). The label is FGS. The script prints, per task, how
often the first grasp of a scene holds (a) in today's ranking (rank 0), (b) when each scene's executed
candidates are re-ranked with the model's p in place of the generator's s, and (c) for the best of them
(any held): (b) on the training rows by scene-grouped 5-fold cross-validation, and on ``--eval`` rows with
the model fitted on all training rows. The re-ranking keeps ``Q = λ1 s_final + λ2 φ_cen + λ3 φ_near`` with
s_final = (1 − λ_H) s + λ_H q_H and swaps s (``s_generator``, recorded in rows of `atap`) for p; the
on-affordance gate is kept.
"""

from __future__ import annotations

import argparse
import gzip
import json
from collections import defaultdict

import numpy as np

from atap.episode.config import ATAPConfig
from atap.grasping.config import RankingConfig, SingleViewConfig
from atap.grasping.success_model import FEATURES, GraspSuccessModel, feature_matrix, fit_logistic


def load_rows(paths: list[str]) -> list[dict]:
    rows = []
    for p in paths:
        with (gzip.open if p.endswith(".gz") else open)(p, "rt") as fh:
            rows += [json.loads(line) for line in fh if line.strip()]
    if not rows:
        raise SystemExit(f"no rows in {paths}")
    if any("s_generator" not in r for r in rows):       # the re-ranking needs s inside s_final
        raise SystemExit(f"rows in {paths} lack s_generator: use rows of a method with grasp hypotheses (atap)")
    return rows


def xy(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(N, F) features and (N,) FGS labels of outcome rows. Rows made before the generator recorded
    q_overlap get it from their overlap as the generator computes it."""
    ref = SingleViewConfig().overlap_ref
    cols = {f: [r[f] if f in r or f != "q_overlap" else min(1.0, r["overlap"] / ref) for r in rows] for f in FEATURES}
    return feature_matrix(cols), np.array([r["fgs"] for r in rows], float)


def first_picks(rows: list[dict], p: np.ndarray | None) -> dict[str, list[tuple[bool, bool, bool]]]:
    """Per task, per scene: (rank 0 held, the re-ranked first held, any held). p: (N,) model p per row, or None."""
    lam1 = RankingConfig().lambdas[0]
    lam_h = ATAPConfig().hypothesis_grasp_weight
    scenes = defaultdict(list)
    for i, r in enumerate(rows):
        scenes[(r["task"], r["seed"])].append(i)
    out = defaultdict(list)
    for (task, _), idx in sorted(scenes.items()):
        idx = sorted(idx, key=lambda i: rows[i]["rank"])
        gate = rows[idx[0]]["on_affordance"]
        same = [i for i in idx if rows[i]["on_affordance"] == gate]
        if p is None:
            pick = idx[0]
        else:   # Q with the generator's s (inside s_final) replaced by p
            pick = max(same, key=lambda i: rows[i]["Q"] + lam1 * (1 - lam_h) * (p[i] - rows[i]["s_generator"]))
        out[task].append((bool(rows[idx[0]]["fgs"]), bool(rows[pick]["fgs"]), any(rows[i]["fgs"] for i in idx)))
    return out


def pick_lines(title: str, picks: dict) -> list[str]:
    out = [title]
    for task, v in sorted(picks.items()):
        a = np.array(v)
        out.append(f"  {task:13s} scenes {len(a):3d}: first held today {a[:, 0].sum():3d}, "
                   f"re-ranked {a[:, 1].sum():3d}, any held {a[:, 2].sum():3d}")
    return out


def cross_validated_p(rows: list[dict], l2: float, folds: int = 5) -> np.ndarray:
    """(N,) p for every row from a model fitted without its scene's fold."""
    keys = sorted({(r["task"], r["seed"]) for r in rows})
    fold_of = {k: i % folds for i, k in enumerate(keys)}
    f = np.array([fold_of[(r["task"], r["seed"])] for r in rows])
    X, y = xy(rows)
    p = np.zeros(len(rows))
    for k in range(folds):
        m = fit_logistic(X[f != k], y[f != k], l2)
        p[f == k] = m.predict(X[f == k])
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", help="training rows (bench_grasp_outcomes.py JSONL, dev seeds)")
    ap.add_argument("--eval", nargs="*", default=[], help="held-out rows to evaluate the fitted model on")
    ap.add_argument("--l2", type=float, default=1.0)
    ap.add_argument("--out", default=None, help="write the model fitted on all training rows here")
    ap.add_argument("--md", default=None, help="also write the printed comparison as this markdown report")
    a = ap.parse_args()
    rows = load_rows(a.rows)
    X, y = xy(rows)
    model = fit_logistic(X, y, a.l2, meta={"fitted_on": a.rows, "script": "benchmarks/fit_grasp_success.py"})
    lines = [f"{len(rows)} training executions, FGS {y.mean():.2f}, l2 {a.l2:g}; standardised coefficients:",
             "  " + ", ".join(f"{n} {c:+.2f}" for n, c in zip(FEATURES, model.coef))]
    lines += pick_lines("training rows, 5-fold cross-validated by scene:",
                        first_picks(rows, cross_validated_p(rows, a.l2)))
    if a.eval:
        ev = load_rows(a.eval)
        lines += pick_lines(f"held-out rows {a.eval}:", first_picks(ev, model.predict(xy(ev)[0])))
    print("\n".join(lines))
    if a.md:
        with open(a.md, "w") as fh:
            fh.write("# Grasp-success model fit\n\n```\n" + "\n".join(lines) + "\n```\n")
    if a.out:
        model.save(a.out)
        GraspSuccessModel.load(a.out)            # it reads back
        print(f"wrote {a.out}")


if __name__ == "__main__":
    main()

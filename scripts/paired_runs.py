"""Scene-by-scene FGS of one method in two results directories (a dev change against its baseline).

    .venv/bin/python scripts/paired_runs.py BASE_DIR CHANGED_DIR [--method atap] [--seeds 0-99] [--out FILE.md]

Per task and over all tasks: the scenes (task, seed) both runs finished without error, FGS of each,
the scenes only one of them solved, the exact two-sided McNemar p on those (``atap.eval.targets
.paired_fgs``), and the mean view changes. Prints markdown; ``--out`` also writes it to a file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from atap.cli import _seeds
from atap.eval.report import load_rows
from atap.eval.targets import paired_fgs


def paired_table(base: list[dict], changed: list[dict], labels: tuple[str, str]) -> list[str]:
    """Markdown table lines comparing the rows of two runs (one method each) scene by scene."""
    rows = [{**r, "variant": labels[0]} for r in base] + [{**r, "variant": labels[1]} for r in changed]
    tasks = sorted({r["task"] for r in rows})
    head = ["task", "scenes", f"FGS {labels[0]}", f"FGS {labels[1]}", f"only {labels[0]}", f"only {labels[1]}",
            "p", f"steps {labels[0]}", f"steps {labels[1]}"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task in tasks + ["all"]:
        sub = [r for r in rows if task == "all" or r["task"] == task]
        p = paired_fgs(sub, *labels)
        if p is None:
            continue
        keys = {(r["task"], r["seed"]) for r in sub if r["variant"] == labels[0] and r.get("status") == "ok"} & \
               {(r["task"], r["seed"]) for r in sub if r["variant"] == labels[1] and r.get("status") == "ok"}
        steps = [np.mean([r["steps"] for r in sub if r["variant"] == v and (r["task"], r["seed"]) in keys])
                 for v in labels]
        fgs = [p.both + p.a_only, p.both + p.b_only]
        out.append(f"| {task} | {p.n} | {fgs[0]} | {fgs[1]} | {p.a_only} | {p.b_only} | {p.p:.2f} | "
                   f"{steps[0]:.2f} | {steps[1]:.2f} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("changed")
    ap.add_argument("--method", default="atap")
    ap.add_argument("--seeds", type=_seeds, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    runs = [[r for r in load_rows(d, a.seeds) if r["method"] == a.method] for d in (a.base, a.changed)]
    for d, rows in zip((a.base, a.changed), runs):
        if len({r.get("config_hash") for r in rows}) > 1:
            raise SystemExit(f"{d}: method {a.method} has rows of several configs; pass one run per directory")
    labels = ("base", "changed")
    lines = [f"`{a.method}` scene by scene: base `{a.base}`, changed `{a.changed}`"
             + (f", seeds {min(a.seeds)}–{max(a.seeds)}" if a.seeds else "") + "\n", *paired_table(*runs, labels)]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.out:
        Path(a.out).write_text(text)


if __name__ == "__main__":
    main()

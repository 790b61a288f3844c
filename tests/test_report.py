"""`atap report` on a hand-written results file: Table I numbers, Wilson CIs, occlusion bins, Table II
pairing, failure flow, compute, error rows counted and shown."""

from __future__ import annotations

import csv
import json

import pytest
from PIL import Image

from atap.cli import main as cli_main
from atap.eval.report import FAILURE_STAGES, load_rows, wilson
from atap.eval.report_files import write_report
from atap.eval.results import RESULTS_FILE, RUNS_FILE, dumps_row

H = "cfg0000000"


def _row(task, seed, method, fgs=False, gs=True, steps=0, o_aff=None, stage=None, status="ok", where=None,
         episode_s=None, config_hash=H):
    from atap.sim.gt_visibility import o_aff_bin

    row = {"schema": 1, "key": f"{task}/{seed}/{method}/{config_hash}", "status": status, "task": task, "seed": seed,
           "method": method, "config": {}, "config_hash": config_hash, "objects": None, "objects_sha": None,
           "gs": bool(gs and status == "ok"), "fgs": bool(fgs and status == "ok"),
           "steps": steps if status == "ok" else None, "o_aff": o_aff,
           "o_aff_bin": o_aff_bin(o_aff) if o_aff is not None else None,
           "failure_stage": None if fgs or status != "ok" else stage,
           "failure_reason": "ok" if fgs else f"{stage} reason", "error": None,
           "timings": {"episode": episode_s, "scene": 0.5, "loop": 0.25, "execution": 0.125,
                       "stage.registration": episode_s / 10} if episode_s else {},
           "runtime": {"executor": "local", "attempts": 1}}
    if status != "ok":
        row["error"] = {"type": "RuntimeError", "message": f"failed in {where}", "traceback": "", "where": where}
    return row


ROWS = [
    # atap, mug: FGS 2/3, GS 3/3, steps 1,2,3; one scene per o_aff bin
    _row("mug-pour", 0, "atap", fgs=True, steps=1, o_aff=0.1, episode_s=1.0),
    _row("mug-pour", 1, "atap", fgs=True, steps=2, o_aff=0.5, episode_s=2.0),
    _row("mug-pour", 2, "atap", fgs=False, steps=3, o_aff=0.9, stage="grasp_execution", episode_s=3.0),
    # atap, knife: FGS 1/3 (an episode error counts as a failure), a scene error is not a scene
    _row("knife-cut", 0, "atap", fgs=True, steps=2, o_aff=0.7, episode_s=4.0),
    _row("knife-cut", 1, "atap", fgs=False, steps=4, o_aff=0.8, stage="affordance_prediction", episode_s=5.0),
    _row("knife-cut", 2, "atap", status="error", where="episode", o_aff=0.65),
    _row("knife-cut", 3, "atap", status="error", where="scene"),
    # atap-single-hyp on three of atap's four high-occlusion scenes, FGS 0/3
    _row("mug-pour", 2, "atap-single-hyp", fgs=False, steps=4, o_aff=0.9, stage="affordance_prediction", episode_s=2.0),
    _row("knife-cut", 0, "atap-single-hyp", fgs=False, steps=5, o_aff=0.7, stage="grasp_selection", episode_s=2.0),
    _row("knife-cut", 1, "atap-single-hyp", fgs=False, steps=3, o_aff=0.8, stage="grasp_selection", episode_s=2.0),
]


@pytest.fixture()
def results(tmp_path):
    lines = [dumps_row(r) for r in ROWS]
    lines.insert(3, lines[3][:40])            # a torn line (killed writer) is ignored
    (tmp_path / RESULTS_FILE).write_text("\n".join(lines) + "\n")
    (tmp_path / RUNS_FILE).write_text(json.dumps({"started_at": "t0", "executor": "local", "workers": 2, "ran": 10,
                                                  "skipped": 0, "wall_s": 60.0, "episodes_per_min": 10.0,
                                                  "complete": True}) + "\n")
    return tmp_path


def test_wilson_interval():
    lo, hi = wilson(2, 3)
    assert lo == pytest.approx(0.20766, abs=1e-5) and hi == pytest.approx(0.93851, abs=1e-5)
    assert wilson(0, 2)[0] == 0.0 and wilson(1, 1)[1] == 1.0
    assert all(x != x for x in wilson(0, 0))


def test_report_tables_and_plot(results):
    assert cli_main(["report", str(results)]) == 0
    names = {p.name for p in results.iterdir()}
    assert {"table.md", "table.csv", "occlusion.md", "occlusion.png", "ablation_high_occlusion.md",
            "failure_flow.md", "compute.md"} <= names

    table = (results / "table.md").read_text()
    atap_line = next(line for line in table.splitlines() if line.startswith("| `atap` |"))
    cells = [c.strip() for c in atap_line.strip("|").split("|")]
    # method | mug GS FGS Steps n | knife GS FGS Steps n | avg GS FGS Steps n | errors
    assert cells[1:5] == ["100.0", "66.7 [20.8, 93.9]", "2.00", "3"]
    assert cells[5:9] == ["66.7", "33.3 [6.1, 79.2]", "3.00", "3"]
    assert cells[9:13] == ["83.3", "50.0 [18.8, 81.2]", "2.50", "6"]
    assert cells[13] == "1 (+1 scene)"
    assert table.index("`atap-single-hyp`") < table.index("| `atap` |")       # paper order, not file order
    assert "## Errors (2 rows)" in table and "failed in scene" in table
    assert "The paper's Table I" in table and "72.7 / 66.3 / 1.65" in table

    with open(results / "table.csv") as f:
        rows = {r["method"]: r for r in csv.DictReader(f)}
    a = rows["atap"]
    assert (a["mug-pour_n"], a["mug-pour_fgs"], a["mug-pour_fgs_ci_low"], a["mug-pour_fgs_ci_high"]) == \
        ("3", "66.67", "20.77", "93.85")
    assert (a["knife-cut_errors"], a["knife-cut_scene_errors"], a["average_gs"], a["average_steps"]) == \
        ("1", "1", "83.33", "2.500")
    assert rows["atap-single-hyp"]["knife-cut_fgs"] == "0.00" and rows["atap-single-hyp"]["mug-pour_n"] == "1"

    occ = (results / "occlusion.md").read_text()
    atap_occ = next(line for line in occ.splitlines() if line.startswith("| `atap` |"))
    assert atap_occ == "| `atap` | 100.0 (1/1), 1.00 | 100.0 (1/1), 2.00 | 25.0 (1/4), 3.00 |"
    assert "Scenes per bin: low 1, moderate 1, high 4." in occ
    with Image.open(results / "occlusion.png") as im:
        assert im.format == "PNG" and im.size[0] > 300 and im.size[1] > 200

    abl = (results / "ablation_high_occlusion.md").read_text()
    assert "every compared method ran: 3 (mug-pour 1, knife-cut 2)" in abl
    assert "| `atap` | 33.3 | [6.1, 79.2] | 3.00 | 3 | 0 |" in abl
    assert "| `atap-single-hyp` | 0.0 | [0.0, 56.1] | 4.00 | 3 | 0 |" in abl
    assert "56.47%" in abl

    flow = (results / "failure_flow.md").read_text()
    assert "| `atap` | 6 | 3 | 0 | 1 | 0 | 1 | 1 | 0 |" in flow
    assert "| `atap` | 6 | 5 | 5 | 4 | 4 | 3 |" in flow
    assert "| `atap-single-hyp` | 3 | 0 | 0 | 1 | 2 | 0 | 0 | 0 |" in flow

    comp = (results / "compute.md").read_text()
    comp_atap = next(line for line in comp.splitlines() if line.startswith("| `atap` |"))
    assert comp_atap.startswith("| `atap` | 5 | 3.00 | 3.00 | 0.50 | 0.25 | 0.12 | 0.300 |")
    assert comp_atap.endswith("| 20.0 |")
    assert "10 episodes in 60 s wall = 10.00 episodes/min" in comp

    cost = (results / "study_cost.md").read_text()   # 2 variants x 2 tasks x 300 scenes at 10 episodes / 60 s
    assert "10.00 episodes/min, these 2 variant(s) on 300 scenes per task (1200 episodes) take **≈ 2.0 h** of wall time with 2 worker(s)" \
        in cost
    assert "× 1200 ≈ 0.9 worker-hours" in cost       # mean of the 8 timed episodes, 2.625 s
    assert "2 variant(s) on 7 scene(s) (mug-pour 3, knife-cut 4): 10 episodes in 60 s" in cost


def test_study_cost_without_runs(tmp_path):
    from atap.eval.report import load_rows
    from atap.eval.study_cost import write_study_cost

    (tmp_path / RESULTS_FILE).write_text(dumps_row(ROWS[0]) + "\n")
    (path,) = write_study_cost(load_rows(tmp_path), tmp_path, tmp_path, scenes_per_task=10)
    assert "nothing to project from" in path.read_text() and "≈" not in path.read_text()


def test_variants_split_by_config_hash(tmp_path):
    rows = [_row("mug-pour", 0, "atap", fgs=True, o_aff=0.1), _row("mug-pour", 0, "atap", o_aff=0.1, config_hash="cfg1111111")]
    (tmp_path / RESULTS_FILE).write_text("".join(dumps_row(r) + "\n" for r in rows))
    assert sorted(r["variant"] for r in load_rows(tmp_path)) == ["atap @cfg0000000", "atap @cfg1111111"]
    write_report(tmp_path)
    assert "`atap @cfg1111111` | 100.0 | 0.0 [0.0, 79.3]" in (tmp_path / "table.md").read_text()


def test_report_errors_and_stage_names(tmp_path):
    from atap.episode.sim_episode import FAILURE_STAGES as EPISODE_STAGES

    assert FAILURE_STAGES == EPISODE_STAGES
    assert cli_main(["report", str(tmp_path / "missing")]) == 2


def test_affordance_accuracy_strict_and_loose(tmp_path):
    """failure_flow.md reports the mean 1 cm precision, the strict share (> 0.5) and the loose share;
    rows written before the fields existed count in n only."""
    rows = []
    for seed, (prec, loose) in enumerate([(0.9, True), (0.4, True), (None, False), (0.8, True)]):
        r = _row("mug-pour", seed, "atap", fgs=False, o_aff=0.1, stage="grasp_execution")
        r.update(affordance_precision=prec, affordance_loose_ok=loose)
        rows.append(r)
    rows.append(_row("mug-pour", 9, "atap", o_aff=0.1, stage="grasp_execution"))          # no fields: old row
    (tmp_path / RESULTS_FILE).write_text("".join(dumps_row(r) + "\n" for r in rows))
    write_report(tmp_path)
    text = (tmp_path / "failure_flow.md").read_text()
    assert "| `atap` | 4 | 3 | 0.70 | 50.0 | 75.0 |" in text


def test_issue_targets_measured_from_rows(tmp_path):
    """targets.md: each target computed from the rows (a change in one row flips its verdict)."""
    from atap.eval.targets import issue_targets, write_targets

    rows = []
    for seed, o in enumerate((0.1, 0.1, 0.9, 0.9)):        # 2 low, 2 high scenes on each task
        for task in ("mug-pour", "knife-cut"):
            r = _row(task, seed, "atap", fgs=True, steps=1, o_aff=o, episode_s=1.0)
            r["timings"].update({"stage.grasp_generation": 0.2, "stage.grasp_ranking": 0.1})
            rows.append(r)
            rows.append(_row(task, seed, "recon-nbv", fgs=seed != 0, steps=4, o_aff=o, episode_s=1.0))
            rows.append(_row(task, seed, "atap-single-hyp", fgs=seed != 2, steps=1, o_aff=o, episode_s=1.0))
    (tmp_path / RESULTS_FILE).write_text("\n".join(dumps_row(r) for r in rows) + "\n")
    got = {t.what: t for t in issue_targets(load_rows(tmp_path))}
    assert got["`atap` − `recon-nbv` average FGS"].measured == "+25.0 points"
    assert got["`atap` − `recon-nbv` average FGS"].met is True
    assert got["`atap` Steps / `recon-nbv` Steps"].met is True            # 1 / 4
    assert got["high occlusion: `atap` FGS against `atap-single-hyp` (paired scenes)"].met is True
    assert got["`atap` median grasp stage (generation + ranking with feasibility) per episode"].measured.startswith("0.30 s")
    assert got["`gt-grasp` FGS on mug-pour"].met is None                   # no gt-grasp rows: not measured
    assert got["occlusion mix on mug-pour: high / low share of scenes"].met is True
    rows[0]["fgs"] = False                                               # atap mug seed 0 fails: still +12.5
    for r in rows:
        if r["method"] == "atap" and r["seed"] == 2:
            r["fgs"] = False                                             # and both high seeds 2: now +0.0
    (tmp_path / RESULTS_FILE).write_text("\n".join(dumps_row(r) for r in rows) + "\n")
    got = {t.what: t for t in issue_targets(load_rows(tmp_path))}
    assert got["`atap` − `recon-nbv` average FGS"].met is False
    assert got["high occlusion: `atap` FGS against `atap-single-hyp` (paired scenes)"].met is False
    text = write_targets(load_rows(tmp_path), tmp_path, tmp_path)[0].read_text()
    assert "**missed**" in text and "not measured" in text


def test_scene_by_scene_comparison_counts_discordant_scenes(tmp_path):
    """targets.md pairs methods on their common scenes: only the scenes one of them solved count, and
    the McNemar p is small only when those go one way; the headroom is what recon-nbv leaves."""
    from atap.eval.targets import paired_fgs, write_targets

    rows = []
    for seed in range(12):
        rows.append(_row("mug-pour", seed, "atap", fgs=seed != 0, o_aff=0.5, episode_s=1.0))
        rows.append(_row("mug-pour", seed, "recon-nbv", fgs=seed in (0, 1, 2), o_aff=0.5, episode_s=1.0))
    rows.append(_row("mug-pour", 12, "atap", fgs=True, o_aff=0.5, episode_s=1.0))   # no recon-nbv row: not paired
    (tmp_path / RESULTS_FILE).write_text("\n".join(dumps_row(r) for r in rows) + "\n")
    p = paired_fgs(load_rows(tmp_path), "atap", "recon-nbv")
    assert (p.n, p.both, p.a_only, p.b_only) == (12, 2, 9, 1)
    assert p.p < 0.05
    even = paired_fgs(load_rows(tmp_path), "atap", "atap")
    assert (even.a_only, even.b_only, even.p) == (0, 0, 1.0)
    text = write_targets(load_rows(tmp_path), tmp_path, tmp_path)[0].read_text()
    assert "| `atap` vs `recon-nbv` | 12 | 2 | 9 | 1 | +66.7 | 0.02 |" in text
    assert "average FGS is 25.0 %" in text and "+10 points needs 35.0 %" in text


def test_scene_rejections_counted_once_per_scene(tmp_path):
    """targets.md lists the sampler's rejected draws per task, each scene counted once (not per method)."""
    from atap.eval.targets import scene_rejections, write_targets

    rows = []
    for method in ("atap", "gt-grasp"):
        for seed, rej in ((0, {"gt_grasp_slip": 2}), (1, {}), (2, {"gt_grasp_slip": 1, "no_affordance_grasp": 1})):
            r = _row("mug-pour", seed, method, fgs=True, o_aff=0.5, episode_s=1.0)
            r["scene"] = {"rejected": rej}
            rows.append(r)
    rows.append(_row("knife-cut", 0, "atap", fgs=True, o_aff=0.5, episode_s=1.0))        # an old row: no scene field
    (tmp_path / RESULTS_FILE).write_text("\n".join(dumps_row(r) for r in rows) + "\n")
    got = scene_rejections(load_rows(tmp_path))
    assert got == {"mug-pour": (3, {"gt_grasp_slip": 3, "no_affordance_grasp": 1}), "knife-cut": (1, {})}
    text = write_targets(load_rows(tmp_path), tmp_path, tmp_path)[0].read_text()
    assert "| mug-pour | 3 | gt_grasp_slip 3, no_affordance_grasp 1 |" in text and "| knife-cut | 1 | none |" in text


def test_report_on_a_seed_subset(results):
    """`atap report DIR --seeds A-B`: the tables count only those seeds and their header says so."""
    assert cli_main(["report", str(results), "--seeds", "0-1"]) == 0
    header = (results / "table.md").read_text().splitlines()[2]
    assert "seeds 0–1" in header and "rows (" in header
    assert len(load_rows(results, {0, 1})) < len(load_rows(results))
    assert cli_main(["report", str(results)]) == 0
    assert "seeds 0–3" in (results / "table.md").read_text()


def test_report_on_a_method_subset(results, capsys):
    """`atap report DIR --methods a,b`: only those methods' rows; an id with no rows is a clear error."""
    assert cli_main(["report", str(results), "--methods", "atap-single-hyp"]) == 0
    table = (results / "table.md").read_text()
    assert "`atap-single-hyp`" in table and "| `atap` |" not in table
    assert {r["method"] for r in load_rows(results, methods={"atap"})} == {"atap"}
    assert cli_main(["report", str(results), "--methods", "atap,recon-nbv"]) != 0
    err = capsys.readouterr().err
    assert "recon-nbv" in err and "it holds atap,atap-single-hyp" in err


def test_target_localisation_section(tmp_path):
    """failure_flow.md: per variant the episodes with a first-frame target IoU, their mean and the share
    with IoU ≥ 0.5 (0.5 itself localised); methods without masks and old rows show "–"."""
    rows = []
    for seed, iou in enumerate([0.9, 0.3, 0.5, None]):
        r = _row("mug-pour", seed, "atap", fgs=iou is not None and iou >= 0.5, o_aff=0.1,
                 stage="target_localisation" if iou is not None else "grasp_selection")
        r["target_iou"] = iou
        rows.append(r)
    rows.append(_row("mug-pour", 4, "atap", o_aff=0.1, stage="grasp_execution"))          # old row: no field
    err = _row("mug-pour", 5, "atap", status="error", where="episode")
    err["target_iou"] = 0.0                                                                 # did not run: not counted
    rows.append(err)
    for seed in range(2):
        r = _row("mug-pour", seed, "gt-grasp", fgs=True, o_aff=0.1)
        r["target_iou"] = None
        rows.append(r)
    (tmp_path / RESULTS_FILE).write_text("".join(dumps_row(r) + "\n" for r in rows))
    write_report(tmp_path)
    text = (tmp_path / "failure_flow.md").read_text()
    section = text[text.index("## Target localisation"):]
    assert "| `atap` | 5 | 3 | 0.57 | 66.7 |" in section
    assert "| `gt-grasp` | 2 | 0 | – | – |" in section
    assert "| `atap` | 6 | 2 | 1 | 0 | 1 | 1 | 1 | 0 |" in text      # the stage counts beside it

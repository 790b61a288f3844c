"""``sensing_targets.md`` (the realistic-perception issue's targets) on hand-written rows: worlds told
apart by sensor, noise scale and mask provider, the paired default-against-ideal difference, the IoU
share, the time ratio, and "not measured" where a world is missing or ambiguous."""

from __future__ import annotations

from test_report import _row

from atap.eval.report import load_rows
from atap.eval.report_files import write_report
from atap.eval.results import RESULTS_FILE, dumps_row
from atap.eval.sensing_targets import sensing_targets, world_of


def _wrow(seed, method, sensor, noise, masks, fgs=True, iou=0.9, loop=2.0, h=None):
    r = _row("mug-pour", seed, method, fgs=fgs, o_aff=0.5, episode_s=loop + 1.0,
             config_hash=h or f"h-{sensor}-{noise}-{masks}")
    r["sim"] = {"world": {"sensor": sensor, "noise_scale": noise}}
    r["config"] = {"mask_provider": masks}
    r["timings"].update(loop=loop, execution=1.0)
    r["target_iou"] = iou
    return r


def _by_what(rows):
    return {t.what: t for t in sensing_targets(rows)}


def test_targets_pair_the_default_with_the_ideal_world():
    rows = ([_wrow(s, "atap", "l515", 1.0, "geometric", fgs=s < 8, iou=0.9 if s else 0.3, loop=3.0) for s in range(10)]
            + [_wrow(s, "atap", "ideal", 1.0, "sim", fgs=s < 9) for s in range(10)]
            + [_wrow(s, "atap", "l515", 2.0, "geometric", fgs=s < 7) for s in range(10)]
            + [_wrow(s, "gt-grasp", "l515", 1.0, "geometric", fgs=s != 3) for s in range(10)])
    for r in rows:
        r["variant"] = r["method"]
    t = _by_what(rows)
    assert world_of(rows[0]) == ("l515", 1.0, "geometric")
    gt = t["`gt-grasp` FGS on mug-pour (realistic default)"]
    assert gt.measured.startswith("90.0 %") and gt.met is False
    iou = t["target localisation: first mask IoU ≥ 0.5 (`atap`, realistic default)"]
    assert iou.measured.startswith("90.0 %") and iou.met is False
    assert t["`atap` average FGS (realistic default)"].met is False           # 80 %
    diff = t["`atap` realistic default − ideal world FGS (paired scenes)"]
    assert diff.measured.startswith("-10.0 points") and diff.met is False
    ratio = t["`atap` median loop + execution, realistic default / ideal world"]
    assert ratio.measured.startswith("1.33×") and ratio.met is True          # (3 + 1) / (2 + 1)
    assert t["`atap` average FGS at noise_scale 2"].met is True               # 70 %


def test_missing_or_ambiguous_worlds_are_not_measured(tmp_path):
    rows = [_wrow(0, "atap", "l515", 1.0, "geometric", h="a"), _wrow(1, "atap", "l515", 1.0, "geometric", h="b")]
    (tmp_path / RESULTS_FILE).write_text("".join(dumps_row(r) + "\n" for r in rows))
    assert "sensing_targets.md" in {p.name for p in write_report(tmp_path)}
    t = sensing_targets(load_rows(tmp_path))
    assert all(x.met is None for x in t), [(x.what, x.met) for x in t]     # two configs on one world: ambiguous
    md = (tmp_path / "sensing_targets.md").read_text()
    assert "0 of 0 measured targets met" in md
    ideal_only = tmp_path / "ideal"
    ideal_only.mkdir()
    (ideal_only / RESULTS_FILE).write_text(dumps_row(_wrow(0, "atap", "ideal", 1.0, "sim")) + "\n")
    assert "sensing_targets.md" not in {p.name for p in write_report(ideal_only)}

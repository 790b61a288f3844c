"""Time `atap plan --bag` (a ROS 1 bag and a ROS 2 bag) against `atap plan` on the same frames' recording folder.

Records a simulated episode (default mug-pour seed 0, 5 frames) with ``atap.episode.recording.record_episode``,
writes its frames as a ROS 1 ``.bag`` and a ROS 2 bag (mcap or sqlite3) the way a RealSense on a Panda
publishes them (``write_episode_bag`` of tests/test_ros_bag.py: colour, aligned depth, camera info, a masks
topic, /tf and /tf_static, plus the extra colour images and out-of-TF frame a real bag has), then times, warm
(one untimed run of each first), in rotating order:

- ``recording``: ``plan_from_recording(DIR)`` (what ``atap plan DIR`` runs);
- ``ros1`` / ``ros2-<storage>``: ``list(plan_from_bag(BAG, instruction, BagSpec(masks=...)))`` (what
  ``atap plan --bag BAG --masks-topic ...`` runs);
- the reading alone: ``load_recording`` against ``list(read_frames(BAG))``.

Prints the median and min seconds of each over ``--repeats`` and the ratio of each bag's median to the
recording's, against the target of at most 1.2x. The decisions are checked to be the same (not the times).

Run: .venv/bin/python benchmarks/bench_ros_replay.py [--task mug-pour] [--seed 0] [--steps 5] [--repeats 5] \
        [--ros2-storage mcap|sqlite3] [--robot perceived] [--recording DIR] [--profile ros1|ros2]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_ros_bag import MASKS, write_episode_bag  # noqa: E402

from atap.episode.recording import load_recording, plan_from_recording, record_episode  # noqa: E402
from atap.ros.bag import read_frames  # noqa: E402
from atap.ros.convert import plan_from_bag  # noqa: E402
from atap.ros.options import BagSpec  # noqa: E402

TARGET = 1.2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="mug-pour")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=5, help="frames to record (the episode may grasp sooner)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ros2-storage", default="mcap", choices=["mcap", "sqlite3"])
    ap.add_argument("--robot", default="perceived", choices=["perceived", "panda", "none"])
    ap.add_argument("--recording", default=None, metavar="DIR", help="use this recording instead of recording one")
    ap.add_argument("--profile", default=None, choices=["ros1", "ros2"],
                    help="also print a cProfile of one warm replay of that bag (top 25 by cumulative time)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_ros_replay_"))
    try:
        run(args, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run(args: argparse.Namespace, tmp: Path) -> None:
    t0 = time.perf_counter()
    rec = Path(args.recording) if args.recording else record_episode(args.task, args.seed, tmp / "rec",
                                                                     steps=args.steps, robot=args.robot)
    t_record = time.perf_counter() - t0
    meta, frames, labels = load_recording(rec)
    if any(lab is None for lab in labels):
        sys.exit(f"{rec}: the benchmark needs a recording with masks (record_episode writes them)")
    ros2 = f"ros2-{args.ros2_storage}"
    bags = {"ros1": write_episode_bag(tmp / "run.bag", "ros1", frames, labels),
            ros2: write_episode_bag(tmp / "run_ros2", args.ros2_storage, frames, labels)}
    spec = BagSpec(masks=MASKS)
    instruction = meta["instruction"]

    plans = {"recording": lambda: plan_from_recording(rec, robot=args.robot)}
    reads = {"recording": lambda: load_recording(rec)}
    for name, bag in bags.items():
        plans[name] = lambda bag=bag: list(plan_from_bag(bag, instruction, spec, robot=args.robot))[-1][1]
        reads[name] = lambda bag=bag: list(read_frames(bag, spec))

    decisions = {name: fn().to_dict() for name, fn in plans.items()}          # warm-up, and the same decisions
    for fn in reads.values():
        fn()
    ref = decisions["recording"]
    key = "T_base_cam" if ref["decision"] == "view" else "T_base_grasp"
    same = {name: d["decision"] == ref["decision"] and np.allclose(d[key], ref[key], atol=1e-6)
            for name, d in decisions.items()}

    times = {name: [] for name in plans}
    read_times = {name: [] for name in reads}
    names = list(plans)
    for r in range(args.repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:            # rotate the order
            t = time.perf_counter()
            plans[name]()
            times[name].append(time.perf_counter() - t)
            t = time.perf_counter()
            reads[name]()
            read_times[name].append(time.perf_counter() - t)

    sizes = {"recording": sum(f.stat().st_size for f in rec.iterdir() if f.is_file())}
    for name, bag in bags.items():
        sizes[name] = bag.stat().st_size if bag.is_file() else sum(f.stat().st_size for f in bag.iterdir())
    h, w = frames[0].depth.shape
    print(f"# ROS bag replay benchmark  python {platform.python_version()}  cpus {os.cpu_count()}  "
          f"repeats {args.repeats} (warm)  robot {args.robot}")
    print(f"# episode {meta.get('source', {}).get('task', args.task)} seed {meta.get('source', {}).get('seed', '?')}: "
          f"{len(frames)} frames {w}x{h}, final decision {ref['decision']}"
          + (f" (recorded in {t_record:.1f} s)" if not args.recording else ""))
    med = {n: statistics.median(v) for n, v in times.items()}
    rmed = {n: statistics.median(v) for n, v in read_times.items()}
    print(f"{'source':<16}{'MB':>7}{'plan median':>13}{'min':>8}{'ratio':>8}{'read median':>13}{'min':>8}"
          f"{'ratio':>8}  same decision")
    for n in names:
        print(f"{n:<16}{sizes[n] / 1e6:>7.1f}{med[n]:>12.3f}s{min(times[n]):>7.3f}s"
              f"{med[n] / med['recording']:>7.2f}x{rmed[n]:>12.3f}s{min(read_times[n]):>7.3f}s"
              f"{rmed[n] / rmed['recording']:>7.2f}x  {same[n]}")
    for n in names[1:]:
        ratio = med[n] / med["recording"]
        print(f"{n}: atap plan --bag / atap plan DIR = {ratio:.2f}x (target <= {TARGET}x: "
              f"{'met' if ratio <= TARGET else 'NOT met'}); reading alone "
              f"{(rmed[n] - rmed['recording']) * 1e3:+.0f} ms per episode")
    print(json.dumps({"plan_median_s": med, "read_median_s": rmed, "ratio": {n: med[n] / med["recording"]
                                                                           for n in names[1:]}}))
    if args.profile:
        name = "ros1" if args.profile == "ros1" else ros2
        prof = cProfile.Profile()
        prof.enable()
        plans[name]()
        prof.disable()
        print(f"\n# cProfile of one {name} replay (cumulative)")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
        print("# of which atap.ros (reading, decoding, sync, TF)")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(r"atap/ros/", 12)


if __name__ == "__main__":
    main()

"""Command-line interface: ``atap parse | scene | demo | record | plan | bench | report | ros-node``.

Each sub-command imports what it needs lazily so ``atap parse`` stays fast.
Exit codes: 0 success, 2 user error (bad instruction, bad input, bad config).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

from atap.errors import AtapError, ConfigError
from atap.ros.options import add_bag_arguments


def _seeds(text: str) -> list[int]:
    """Parse "0-99" or "1,5,7" or "3" into a list of ints."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}; use e.g. 0-99 or 1,5,7")
    return out


def cmd_parse(args: argparse.Namespace) -> int:
    from atap.perception.task import make_task_parser

    spec = make_task_parser(args.parser).parse(args.instruction)
    print(json.dumps(spec.to_dict()))
    return 0


def cmd_scene_show(args: argparse.Namespace) -> int:
    from atap.eval.scene_report import save_scene_figure
    from atap.sim.scenes import sample_scene

    world, scene = sample_scene(args.task, args.seed, objects_file=args.objects)
    save_scene_figure(world, scene, args.out)
    print(json.dumps({"out": args.out, **scene.summary()}))
    return 0


def cmd_scene_stats(args: argparse.Namespace) -> int:
    from atap.eval.bench import load_study_config
    from atap.eval.scene_report import occlusion_stats

    config, sim = load_study_config(args.config, _with_backend(args))
    stats = occlusion_stats(args.task, args.seeds, objects_file=args.objects, progress=not args.quiet,
                            scene_cache=args.scene_cache, planner=config.planner, sim=sim)
    print(stats.format())
    if args.json:
        with open(args.json, "w") as f:
            json.dump(stats.to_dict(), f, indent=1)
    return 0


def _with_backend(args: argparse.Namespace) -> list[str]:
    """The --set overrides plus ``world.backend=NAME`` for --backend (commands without it: --set alone)."""
    backend = getattr(args, "backend", None)
    return list(args.set) + ([f"world.backend={backend}"] if backend else [])


def cmd_demo(args: argparse.Namespace) -> int:
    from atap.eval.demo import run_demo

    result = run_demo(args.task, args.seed, args.out, method=args.method, instruction=args.instruction, rrd=args.rrd,
                      overrides=_with_backend(args))
    return 0 if result is not None else 1


def cmd_record(args: argparse.Namespace) -> int:
    if args.from_bag:
        from atap.ros.convert import cmd_record_bag

        return cmd_record_bag(args)
    from atap.episode.recording import record_episode

    path = record_episode(args.task, args.seed, args.out, steps=args.steps)
    print(json.dumps({"recording": str(path)}))
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from atap.episode.recording import plan_from_recording

    recorder = None
    if args.rrd:
        from atap.eval.viewer import RerunRecorder

        recorder = RerunRecorder(args.rrd, name=f"plan-{args.recording or args.bag}")
    try:
        if args.bag or not args.recording:
            if bool(args.bag) == bool(args.recording):
                raise ConfigError("give a recording directory or --bag FILE (one of them)")
            from atap.ros.convert import cmd_plan_bag

            return cmd_plan_bag(args, observers=[recorder] if recorder else ())
        decision = plan_from_recording(args.recording, observers=[recorder] if recorder else ())
    finally:
        if recorder is not None:
            recorder.close()
    print(json.dumps(decision.to_dict(), indent=1))
    return 0


def _csv(text: str) -> list[str]:
    """Parse "a,b,c" into ["a", "b", "c"] (blank items dropped)."""
    return [t.strip() for t in text.split(",") if t.strip()]


#: The scene splits: dev seeds for tuning and every development figure; test seeds only for the final
#: reported table, run once with the parameters frozen (the paper: "all parameters are fixed before
#: evaluation"). Each world takes test seeds no earlier run used; each later split continues the one
#: before once its seeds are spent, declared before any run read it ("test2" and "test3" 2026-12-17,
#: "test4" and "test5" 2026-12-18, "test6" 2026-12-18 before its run, "test7" 2026-12-18 before its run).
SPLITS = {"dev": "0-99", "test": "1000-1099", "test2": "1100-1199", "test3": "1200-1299", "test4": "1300-1399",
          "test5": "1400-1499", "test6": "1500-1599", "test7": "1600-1699",
          "test8": "1700-1999"}   # test8: the view-space study (issue 33), run once at its declared freeze


def parse_budgets(text: str) -> list[int]:
    """``--budgets 0,1,2,3,5`` -> [0, 1, 2, 3, 5]; ConfigError for an empty list, a non-integer or a negative T."""
    out = []
    for item in (x.strip() for x in str(text).split(",")):
        try:
            t = int(item)
        except ValueError:
            t = None
        if t is None or str(t) != item.lstrip("+") or t < 0:
            raise ConfigError(f"--budgets: {item!r} is not a view budget; give integers T >= 0, e.g. 0,1,2,3,5")
        out.append(t)
    if len(set(out)) != len(out):
        raise ConfigError(f"--budgets lists a T twice: {text!r}")
    return out


def cmd_bench(args: argparse.Namespace) -> int:
    from atap.episode.methods import METHODS
    from atap.eval.bench import load_study_config, plan_episodes, run_bench
    from atap.sim.scene_cache import default_cache_dir

    if args.split and args.seeds is not None:
        raise ConfigError(f"give --split {args.split} or --seeds, not both")
    seeds = args.seeds if args.seeds is not None else _seeds(SPLITS[args.split or "dev"])
    config, sim = load_study_config(args.config, _with_backend(args))
    methods = args.methods if args.methods else list(METHODS)
    budgets = parse_budgets(args.budgets) if args.budgets is not None else [None]
    if args.rrd_dir:
        from atap.eval.viewer import require_rerun

        require_rerun()   # fail before any episode runs
    specs = []
    for T in budgets:    # one study per view budget, into the same results (the config hash tells them apart)
        cfg = config if T is None else replace(config, planner=replace(config.planner, T=T))
        specs += plan_episodes(args.tasks, seeds, methods, cfg, objects_file=args.objects,
                               with_trace=args.artifacts, rrd_dir=args.rrd_dir, sim=sim,
                               scene_cache="" if args.no_scene_cache else (
                                   args.scene_cache or default_cache_dir() or os.path.join(args.out, "scene_cache")))
    summary = run_bench(specs, args.out, executor=args.executor, workers=args.workers, ray_address=args.ray_address,
                        retries=args.retries, artifacts=args.artifacts, retry_errors=args.retry_errors,
                        progress=not args.quiet,
                        argv={k: v for k, v in vars(args).items() if k != "func"})
    label = (lambda s: s.method) if args.budgets is None else (lambda s: f"{s.method}@T={s.config['planner']['T']}")
    print(json.dumps({**summary.to_dict(), "config_hash": {label(s): s.config_hash for s in specs}}))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from atap.eval.report import load_rows
    from atap.eval.report_files import write_report
    from atap.eval.results import RESULTS_FILE
    from atap.eval.targets import write_targets

    seeds = set(args.seeds) if args.seeds is not None else None
    methods = set(args.methods.split(",")) if args.methods else None
    rows = load_rows(args.results, seeds) if (Path(args.results) / RESULTS_FILE).exists() else []
    present = {r["method"] for r in rows}
    if rows and methods and methods - present:
        raise ConfigError(f"--methods {','.join(sorted(methods - present))}: no such rows in {args.results}; "
                          f"it holds {','.join(sorted(present))}")
    written = write_report(args.results, seeds, methods)
    rows = [r for r in rows if methods is None or r["method"] in methods]     # variants are per method
    written += write_targets(rows, Path(args.results), args.results)
    print(json.dumps({"results": args.results, "written": [str(p) for p in written]}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="atap", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("parse", help="map an instruction to a TaskSpec (JSON)")
    s.add_argument("instruction")
    s.add_argument("--parser", default="keyword", help="task parser id (keyword | chat | embedding)")
    s.set_defaults(func=cmd_parse)

    scene = sub.add_parser("scene", help="inspect simulated scenes").add_subparsers(dest="scene_cmd", required=True)
    s = scene.add_parser("show", help="render a seeded scene to a PNG")
    s.add_argument("--task", default="mug-pour")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--objects", default=None, help="YAML user-object spec")
    s.add_argument("--out", default="scene.png")
    s.set_defaults(func=cmd_scene_show)
    s = scene.add_parser("stats", help="o_aff and v_aff histograms and bin counts over seeds")
    s.add_argument("--task", default="mug-pour")
    s.add_argument("--seeds", type=_seeds, default=_seeds("0-99"))
    s.add_argument("--objects", default=None)
    s.add_argument("--scene-cache", default=None, help="directory of accepted scene draws (as atap bench)")
    s.add_argument("--config", default=None, help="YAML config, as atap bench (its world / scene / planner)")
    s.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override, as atap bench (e.g. --set scene.mode_weights='{mug: {bin: 1}}')")
    s.add_argument("--json", default=None, help="also write the stats as JSON here")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_scene_stats)

    s = sub.add_parser("demo", help="run one episode and write a PNG report")
    s.add_argument("--task", default="mug-pour")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--method", default="atap")
    s.add_argument("--instruction", default=None, help="default: the task's canonical instruction")
    s.add_argument("--out", default="out/demo")
    s.add_argument("--rrd", default=None, metavar="FILE",
                   help="also write a rerun recording of every step (needs atap[viewer]; open with `rerun FILE`)")
    s.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override the world (world.backend=maniskill3, world.noise_scale=2, scene.…, execution.…) "
                        "or the method's config, as in `atap bench --set`")
    s.add_argument("--backend", default=None, metavar="NAME",
                   help="physics backend, pybullet (default) or maniskill3: short for --set world.backend=NAME")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("record", help="write a recorded episode (frames + poses) from the simulator")
    s.add_argument("--task", default="mug-pour")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--steps", type=int, default=1, help="number of frames to record (ATAP views)")
    s.add_argument("--from-bag", default=None, metavar="FILE",
                   help="convert this ROS 1 .bag / ROS 2 bag instead of simulating (docs/ros.md)")
    s.add_argument("out")
    add_bag_arguments(s)
    s.set_defaults(func=cmd_record)

    s = sub.add_parser("plan", help="run the planner over a recording (or a ROS bag) and print the decision")
    s.add_argument("recording", nargs="?", default=None)
    s.add_argument("--bag", default=None, metavar="FILE",
                   help="replay a ROS 1 .bag / ROS 2 bag instead: one JSON line per synchronized frame")
    s.add_argument("--rrd", default=None, metavar="FILE",
                   help="also write a rerun recording of the steps (atap[viewer])")
    add_bag_arguments(s)
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("bench", help="run methods × tasks × seeds into a resumable results.jsonl")
    s.add_argument("--tasks", type=_csv, default=_csv("mug-pour,knife-cut,scissors-cut"),
                   help="comma-separated task ids (default: all three)")
    s.add_argument("--seeds", type=_seeds, default=None, help="e.g. 0-9 or 1,5,7 (default: the --split's seeds)")
    s.add_argument("--split", choices=sorted(SPLITS), default=None,
                   help=f"dev = seeds {SPLITS['dev']} (default; tuning); "
                        + ", ".join(f"{k} = {v}" for k, v in SPLITS.items() if k != "dev")
                        + " (final tables, frozen parameters)")
    s.add_argument("--methods", type=_csv, default=None, help="comma-separated method ids (default: all registered)")
    s.add_argument("--out", required=True, help="results directory, e.g. results/NAME")
    s.add_argument("--workers", type=int, default=None, help="parallel episodes (default: CPU count)")
    s.add_argument("--executor", default="local", choices=["local", "ray", "inline"],
                   help="local process pool (default), Ray tasks, or inline (this process, debugging)")
    s.add_argument("--ray-address", default=None, help="existing Ray cluster (default: start a local one)")
    s.add_argument("--objects", default=None, help="YAML user-object spec: scenes use these objects")
    s.add_argument("--config", default=None,
                   help="YAML config (any subset of the ATAP sections and of world / scene / execution)")
    s.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="config override, repeatable (e.g. --set planner.T=3, "
                        "--set world.sensor=d435, --set world.noise_scale=2, --set mask_provider=sim)")
    s.add_argument("--backend", default=None, metavar="NAME",
                   help="physics backend, pybullet (default) or maniskill3: short for --set world.backend=NAME")
    s.add_argument("--budgets", default=None, metavar="T,T,...",
                   help="run every method at each view budget planner.T (e.g. 0,1,2,3,5) into the same results; "
                        "`atap report` then draws FGS against T (budget.md / budget.png)")
    s.add_argument("--artifacts", action="store_true", help="also write each episode's full JSON (with trace)")
    s.add_argument("--rrd-dir", default=None, metavar="DIR",
                   help="also write one rerun recording per episode into DIR (needs atap[viewer]; off by default)")
    s.add_argument("--scene-cache", default=None, metavar="DIR",
                   help="where the methods of a (task, seed) share its drawn scene (default: $ATAP_SCENE_CACHE, else "
                        "OUT/scene_cache; rows are the same without it)")
    s.add_argument("--no-scene-cache", action="store_true", help="draw every episode's scene afresh")
    s.add_argument("--retries", type=int, default=1, help="re-runs of a failed or lost episode (default 1)")
    s.add_argument("--retry-errors", action="store_true", help="re-run episodes whose stored row is an error")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_bench)

    s = sub.add_parser("report", help="tables, occlusion plot, ablation, failure flow, compute, targets from a results dir")
    s.add_argument("results", help="results directory written by `atap bench`")
    s.add_argument("--seeds", type=_seeds, default=None,
                   help="report only these seeds, e.g. the complete blocks of a study still running (1000-1029)")
    s.add_argument("--methods", default=None,
                   help="report only these comma-separated method ids (e.g. the methods one split ran)")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("ros-node", add_help=False,
                       help="the live ROS 1 planner node (docs/ros.md; `atap ros-node --help`)")
    s.add_argument("node_args", nargs=argparse.REMAINDER)
    s.set_defaults(func=lambda a: cmd_ros_node(a.node_args))
    return p


def cmd_ros_node(argv: list[str]) -> int:
    """``atap ros-node ...``: :func:`atap.ros.node.main` with the rest of the command line (ROS remappings too)."""
    from atap.ros.node import main as node_main

    return node_main(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["ros-node"]:       # its own options and ROS remappings (name:=value) go to the node
        return cmd_ros_node(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except AtapError as e:
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2

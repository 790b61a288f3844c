"""A session over a bag's synchronized frames (``atap plan --bag``), and a bag to a recording folder
(``atap record --from-bag``), both by the code of :mod:`atap.episode.recording`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

from atap.episode.config import ATAPConfig
from atap.episode.decisions import GraspDecision, NextView
from atap.episode.recording import FORMAT, RecordedMasks, robot_for, write_frame
from atap.episode.session import ATAP
from atap.errors import ConfigError
from atap.perception.types import SceneMasks
from atap.ros.bag import BagFrame, read_frames
from atap.ros.options import BagSpec, spec_from_args


def plan_from_bag(path: str | Path, instruction: str, spec: BagSpec = BagSpec(), robot: str = "perceived",
                  config: ATAPConfig | None = None, observers=(), strict_tf: bool = False,
                  notes: list[str] | None = None) -> Iterator[tuple[BagFrame, NextView | GraspDecision]]:
    """(frame, decision after it) per synchronized frame, as :func:`atap.episode.recording.plan_from_recording`
    steps a recording's frames: the first frame starts the session, each next one is ``session.step(obs)``,
    and the replay stops after the first decision that is not a NextView. With ``spec.masks`` the frames'
    label images are the masks (:class:`atap.episode.recording.RecordedMasks`), else the geometric segmenter."""
    config = config or ATAPConfig()
    labels: list = []                       # RecordedMasks reads this list as the frames arrive
    provider = RecordedMasks(labels) if spec.masks else None
    if provider is None:
        config = config.replace(mask_provider="geometric")
    session = None
    for frame in read_frames(path, spec, strict_tf=strict_tf, notes=notes):
        labels.append(frame.labels)
        if session is None:
            session = ATAP(config, robot=robot_for(robot, config.planned_hand),
                           mask_provider=provider).start(instruction, frame.obs)
            for fn in observers:
                session.add_observer(fn)
            decision = session.step()
        else:
            decision = session.step(frame.obs)
        yield frame, decision
        if not isinstance(decision, NextView):
            return


def bag_to_recording(path: str | Path, out: str | Path, instruction: str, spec: BagSpec = BagSpec(),
                     robot: str = "perceived", strict_tf: bool = False, notes: list[str] | None = None) -> Path:
    """Write every synchronized frame of a bag as a recording folder (:mod:`atap.episode.recording`'s format;
    depth as float32 .npy); returns ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for frame in read_frames(path, spec, strict_tf=strict_tf, notes=notes):
        masks = None
        if frame.labels is not None:
            masks = SceneMasks(target=frame.labels == 1,
                               others=[frame.labels == v for v in sorted(set(frame.labels.flat) - {0, 1})])
        entries.append({**write_frame(out, frame.index, frame.obs, masks), "stamp_ns": frame.stamp_ns})
    meta = {"format": FORMAT, "instruction": instruction, "robot": robot, "frames": entries,
            "source": {"bag": str(path), "spec": vars(spec)}}
    (out / "episode.json").write_text(json.dumps(meta, indent=1))
    return out


def _instruction(args: argparse.Namespace, flag: str) -> str:
    if not args.instruction:
        raise ConfigError(f"{flag} needs --instruction (a bag holds none), e.g. --instruction 'pour some water'")
    return args.instruction


def _print_notes(notes: list[str]) -> None:
    for n in notes:
        print(f"note: {n}", file=sys.stderr)


def cmd_plan_bag(args: argparse.Namespace, observers=()) -> int:
    """``atap plan --bag FILE``: one JSON line per synchronized frame, the decision's dict with the frame's
    index and stamp (seconds)."""
    notes: list[str] = []
    try:
        for frame, decision in plan_from_bag(args.bag, _instruction(args, "--bag"), spec_from_args(args),
                                             robot=args.robot, observers=observers, notes=notes):
            print(json.dumps({"frame": frame.index, "stamp": frame.stamp_ns * 1e-9, **decision.to_dict()}),
                  flush=True)
    finally:
        _print_notes(notes)
    return 0


def cmd_record_bag(args: argparse.Namespace) -> int:
    """``atap record --from-bag FILE OUT``: the bag as a recording folder."""
    notes: list[str] = []
    try:
        out = bag_to_recording(args.from_bag, args.out, _instruction(args, "--from-bag"), spec_from_args(args),
                               robot=args.robot, notes=notes)
    finally:
        _print_notes(notes)
    print(json.dumps({"recording": str(out), "frames": len(json.loads((out / "episode.json").read_text())["frames"])}))
    return 0

"""Recorded episodes: the real-robot path without the simulator.

Format (a directory)::

    episode.json   {"format": "atap-recording/1", "instruction": "...", "robot": "panda" | "none",
                    "config": {...ATAPConfig overrides, optional...},
                    "frames": [{"rgb": "000_rgb.png",
                                "depth": "000_depth.npy" (float32 metres, NaN invalid)
                                         | "000_depth.png" (uint16 millimetres, 0 invalid),
                                "K": [[fx,0,cx],[0,fy,cy],[0,0,1]],
                                "T_base_cam": 4x4 (OpenCV camera axes, base frame),
                                "T_base_ee": 4x4 | null,
                                "masks": "000_masks.png" (optional uint16 label image:
                                         0 none, 1 target, 2.. other objects)}, ...]}

Without ``masks`` the geometric segmenter (table plane + clustering) segments the frames.
``atap plan DIR`` runs a session over the frames in order and prints the next decision.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from atap.episode.config import ATAPConfig
from atap.episode.decisions import GraspDecision, NextView
from atap.episode.session import ATAP, AnyPose
from atap.errors import ConfigError, InvalidObservationError
from atap.observation import Observation
from atap.perception.types import SceneMasks, TaskSpec

FORMAT = "atap-recording/1"


class RecordedMasks:
    """Mask provider replaying per-frame label images (1 = target, 2.. = other objects), at the camera's
    resolution; a frame the session decimated reads each block's centre label (as ``Observation.decimated``)."""

    def __init__(self, label_images: list[np.ndarray | None]):
        self.label_images = label_images
        self.i = 0

    def reset(self) -> None:
        self.i = 0

    def masks(self, obs: Observation, task: TaskSpec) -> SceneMasks:
        lab = self.label_images[self.i]
        self.i += 1
        if lab is None:
            raise InvalidObservationError(f"frame {self.i - 1} of the recording has no masks; "
                                          "give every frame a masks image or none at all")
        if lab.shape != obs.shape:   # masks given at the camera's resolution, the frame already decimated
            step = lab.shape[1] // obs.shape[1]
            lab = lab[step // 2::step, step // 2::step][:obs.shape[0], :obs.shape[1]]
        if lab.shape != obs.shape:
            raise InvalidObservationError(f"frame {self.i - 1}: masks image {lab.shape} does not match the frame "
                                          f"{obs.shape} nor a decimation of it")
        others = [lab == v for v in np.unique(lab) if v >= 2]
        return SceneMasks(target=lab == 1, others=others)


def label_image(masks: SceneMasks) -> np.ndarray:
    """(H, W) uint16 label image of a SceneMasks (0 none, 1 target, 2.. others)."""
    lab = np.zeros(masks.target.shape, np.uint16)
    for i, m in enumerate(masks.others):
        lab[m] = i + 2
    lab[masks.target] = 1
    return lab


def write_frame(out: Path, i: int, obs: Observation, masks: SceneMasks | None) -> dict:
    """Write one frame's files under ``out``; returns its episode.json entry."""
    Image.fromarray(obs.rgb).save(out / f"{i:03d}_rgb.png")
    np.save(out / f"{i:03d}_depth.npy", obs.depth.astype(np.float32))
    entry = {"rgb": f"{i:03d}_rgb.png", "depth": f"{i:03d}_depth.npy", "K": obs.K.tolist(),
             "T_base_cam": obs.T_base_cam.tolist(),
             "T_base_ee": None if obs.T_base_ee is None else obs.T_base_ee.tolist()}
    if masks is not None:
        Image.fromarray(label_image(masks)).save(out / f"{i:03d}_masks.png")
        entry["masks"] = f"{i:03d}_masks.png"
    return entry


def _read_depth(path: Path) -> np.ndarray:
    if path.suffix == ".npy":
        d = np.load(path).astype(np.float32)
    else:
        raw = np.asarray(Image.open(path))
        if raw.dtype != np.uint16:
            raise InvalidObservationError(f"{path}: depth PNGs must be 16-bit millimetres, got {raw.dtype}")
        d = raw.astype(np.float32) / 1000.0
        d[raw == 0] = np.nan
    return d


def load_recording(path: str | Path) -> tuple[dict, list[Observation], list[np.ndarray | None]]:
    """(episode.json dict, frames, per-frame label images or None) of a recording directory."""
    root = Path(path)
    meta_path = root / "episode.json"
    if not meta_path.exists():
        raise ConfigError(f"{root} is not a recording: {meta_path} is missing (see atap.episode.recording)")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as e:
        raise ConfigError(f"{meta_path} is not valid JSON ({e}); re-record it with `atap record`") from None
    if not isinstance(meta, dict) or not meta.get("frames"):
        raise ConfigError(f"{meta_path} lists no frames")
    if not isinstance(meta.get("instruction"), str):
        raise ConfigError(f"{meta_path} has no \"instruction\" string (e.g. \"pour some water\")")
    frames, labels = [], []
    for i, f in enumerate(meta["frames"]):
        try:
            rgb = np.asarray(Image.open(root / f["rgb"]).convert("RGB"))
            depth = _read_depth(root / f["depth"])
            obs = Observation(rgb=rgb, depth=depth, K=np.array(f["K"], float), T_base_cam=np.array(f["T_base_cam"], float),
                              T_base_ee=None if f.get("T_base_ee") is None else np.array(f["T_base_ee"], float))
            label = np.asarray(Image.open(root / f["masks"])).astype(np.int64) if f.get("masks") else None
        except (KeyError, TypeError, OSError) as e:
            raise ConfigError(f"{meta_path}: frame {i} is incomplete or unreadable ({type(e).__name__}: {e})") from e
        except InvalidObservationError:
            raise
        except ValueError as e:      # ragged K / T_base_cam lists
            raise InvalidObservationError(f"{meta_path}: frame {i} has a malformed K or pose ({e}); K must be 3x3 "
                                          "and T_base_cam 4x4 nested lists") from e
        frames.append(obs.validate())
        labels.append(label)
    return meta, frames, labels


def robot_for(name: str, hand: str = "panda"):
    """Reachability model by name: "perceived" (kinematic Panda + table, collisions of the hand model
    ``hand`` (``atap.grasping.gripper.HANDS``) with the observed points), "panda" (kinematic Panda +
    table, no scene objects) or "none"."""
    if name == "none":
        return AnyPose()
    if name in ("panda", "perceived"):
        from atap.episode.robots import PandaKinematicChecker, PerceivedSceneChecker
        from atap.grasping.gripper import HANDS

        return PandaKinematicChecker() if name == "panda" else PerceivedSceneChecker(hand=HANDS[hand])
    raise ConfigError(f"unknown robot {name!r}; use 'perceived', 'panda' or 'none'")


def plan_from_recording(path: str | Path, robot: str | None = None, observers=()) -> NextView | GraspDecision:
    """Run an ATAP session over the recorded frames in order; return the decision after the last.
    observers: called with each step's StepSnapshot (:mod:`atap.episode.snapshot`)."""
    meta, frames, labels = load_recording(path)
    config = ATAPConfig.from_dict({**ATAPConfig().to_dict(), **meta.get("config", {})})
    has_masks = [lab is not None for lab in labels]
    if any(has_masks) and not all(has_masks):
        raise ConfigError("some frames have masks and some do not; give masks for all frames or none")
    provider = RecordedMasks(labels) if all(has_masks) else None
    if provider is None:
        config = config.replace(mask_provider="geometric")
    atap = ATAP(config, robot=robot_for(robot or meta.get("robot", "perceived"), config.planned_hand),
                mask_provider=provider)
    session = atap.start(meta["instruction"], frames[0])
    for fn in observers:
        session.add_observer(fn)
    decision = session.step()
    for obs in frames[1:]:
        if not isinstance(decision, NextView):
            break
        decision = session.step(obs)
    return decision


def record_episode(task: str, seed: int, out: str | Path, steps: int = 1, robot: str = "perceived") -> Path:
    """Run ATAP live in the simulator for ``steps`` frames and write them as a recording.

    The live session uses the same robot model as ``atap plan`` (default: the perceived-scene Panda), so
    planning on the recording reproduces its decision; that decision is stored in
    ``live_decision.json``.
    """
    from atap.episode.sim_episode import drive_session
    from atap.perception.masks import make_mask_provider
    from atap.sim.scenes import sample_scene

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    world, scene = sample_scene(task, seed)
    try:
        config = ATAPConfig().replace(mask_provider="sim")      # the live session reads the sim label image
        sim_masks = make_mask_provider("sim")
        recorded: list[SceneMasks] = []
        raw: list[Observation] = []
        entries = []

        class _Tap:
            """The sim provider, keeping each frame's masks for the recording."""

            def reset(self):
                sim_masks.reset()

            def masks(self, obs, spec):
                m = sim_masks.masks(obs, spec)
                recorded.append(m)
                return m

        class _Camera:
            """The world, keeping each camera frame as the robot would record it."""

            def __getattr__(self, name):
                return getattr(world, name)

            def observe(self):
                raw.append(world.observe())
                return raw[-1]

        cam = _Camera()
        session = ATAP(config, robot=robot_for(robot, config.planned_hand),
                       mask_provider=_Tap()).start(scene.task.instruction, cam.observe())
        decision, _ = drive_session(session, cam, max_frames=steps, grasp_if_unreachable=False)
        for i, (obs, m) in enumerate(zip(raw, recorded)):
            step = obs.shape[1] // m.target.shape[1]    # masks of the decimated frame, written at the camera's size
            up = SceneMasks(target=np.kron(m.target, np.ones((step, step), bool)),
                            others=[np.kron(o, np.ones((step, step), bool)) for o in m.others])
            entries.append(write_frame(out, i, Observation(obs.rgb, obs.depth, obs.K, obs.T_base_cam, obs.T_base_ee), up))
        meta = {"format": FORMAT, "instruction": scene.task.instruction, "robot": robot, "frames": entries,
                "source": {"task": task, "seed": seed}}
        (out / "episode.json").write_text(json.dumps(meta, indent=1))
        (out / "live_decision.json").write_text(json.dumps(decision.to_dict(), indent=1))
        return out
    finally:
        world.close()

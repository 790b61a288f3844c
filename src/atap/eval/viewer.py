"""A 3D recording of an episode for the rerun viewer (``pip install 'atap[viewer]'``; ``rerun FILE.rrd``).

:class:`RerunRecorder` is a session observer (``session.add_observer``): it logs each
:class:`~atap.episode.snapshot.StepSnapshot` on rerun's ``step`` timeline. Entity tree::

    world/camera                      Transform3D (T_base_cam of the step's frame)
    world/camera/image                Pinhole (K, OpenCV axes), with rgb (Image) and depth (DepthImage, m)
    world/target_cloud                accumulated target cloud P_obs
    world/scene_cloud                 observed non-target points near the target
    world/occluders                   occluder boxes B_t
    world/hypotheses/k{k}/completion  completed points of h_k, coloured by w_k (viridis)
    world/hypotheses/k{k}/affordance  A^(k): verified points green, unverified orange
    world/views/candidates            the candidate views, feasible ones coloured by score, infeasible grey
    world/views/chosen                v* as a camera frustum (Transform3D + Pinhole)
    world/grasp/candidates            grasp stage: the top-ranked candidates as gripper line models (label Q)
    world/grasp/chosen                the executed gripper, with Q(g) and its terms in the label
    scalars/H_t, scalars/r_t, scalars/hypotheses/k{k}/{rho,w}, scalars/grasp/{Q,s,phi_cen,phi_near}
    text/step                         the step's decision and notes
    eval/...                          evaluation only, never seen by the planner: the GT meshes, the GT
                                      affordance, the episode outcome (:meth:`log_ground_truth`, :meth:`log_outcome`)

Without rerun-sdk, constructing a recorder raises MissingDependencyError with the install hint.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from atap.episode.snapshot import StepSnapshot
from atap.errors import MissingDependencyError
from atap.geometry.transforms import apply
from atap.robot import PANDA_FINGER_LENGTH

INSTALL_HINT = "pip install 'atap[viewer]' (or: pip install -r requirements-viewer.lock)"
TIMELINE = "step"
GREY, GREEN, ORANGE, RED = (150, 150, 150), (40, 200, 60), (255, 150, 30), (230, 40, 40)
STEM = 0.05  #: gripper line model: wrist stem behind the palm (m)


def require_rerun():
    """The rerun module, or MissingDependencyError naming the extra to install."""
    try:
        import rerun
    except ImportError as e:
        raise MissingDependencyError(f"the 3D recording (--rrd) needs rerun-sdk, which is not installed: "
                                     f"{INSTALL_HINT}") from e
    return rerun


def colormap(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """(N, 3) uint8 viridis colours of values (N,) scaled to [lo, hi] (default: their range)."""
    from matplotlib import colormaps

    v = np.asarray(values, float).reshape(-1)
    if lo is None:
        lo = float(v.min()) if len(v) else 0.0
    if hi is None:
        hi = float(v.max()) if len(v) else 1.0
    x = np.clip((v - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full(len(v), 0.5)
    return (colormaps["viridis"](x)[:, :3] * 255).astype(np.uint8)


def gripper_lines(T_base_grasp: np.ndarray, width: float) -> list[np.ndarray]:
    """Line model of the parallel gripper at a grasp (atap.robot grasp frame): the two fingers at
    y = ±width/2 along the approach z, the palm bar and the wrist stem. Returns 3 polylines (k, 3)."""
    h, L = width / 2.0, PANDA_FINGER_LENGTH
    u = np.array([[0, -h, 0], [0, -h, -L], [0, h, -L], [0, h, 0]], float)          # fingers + palm
    stem = np.array([[0, 0, -L], [0, 0, -L - STEM]], float)
    tips = np.array([[0, -h, 0], [0, h, 0]], float)                                  # closing line
    return [apply(T_base_grasp, p) for p in (u, stem, tips)]


class RerunRecorder:
    """Session observer that writes a ``.rrd`` file; ``seconds`` is the time spent logging."""

    def __init__(self, path: str | Path, application_id: str = "atap", name: str | None = None):
        self.rr = require_rerun()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = self.rr.RecordingStream(application_id, recording_id=name)
        self.rec.save(str(self.path))
        self.seconds = 0.0
        self.n_steps = 0
        self._closed = False

    # ------------------------------------------------------------------ the planner's view
    def __call__(self, snap: StepSnapshot) -> None:
        t0 = time.perf_counter()
        rr, rec = self.rr, self.rec
        rec.set_time(TIMELINE, sequence=int(snap.t))
        self._log_camera("world/camera", snap.observation.T_base_cam, snap.observation.K, snap.observation.shape)
        obs = snap.observation
        rec.log("world/camera/image/rgb", rr.Image(obs.rgb))
        depth = np.nan_to_num(obs.depth, nan=0.0).astype(np.float32)     # rerun: 0 = no depth
        rec.log("world/camera/image/depth", rr.DepthImage(depth, meter=1.0))
        rec.log("world/target_cloud", rr.Points3D(snap.target_points, colors=(70, 130, 230), radii=0.0015))
        rec.log("world/scene_cloud", rr.Points3D(snap.scene_points, colors=GREY, radii=0.001))
        self._log_boxes(snap.boxes)
        rec.log("scalars/H_t", rr.Scalars(float(snap.H_t)))
        if snap.record.get("r_t") is not None:
            rec.log("scalars/r_t", rr.Scalars(float(snap.record["r_t"])))
        rec.log("world/hypotheses", rr.Clear(recursive=True))
        for k, h in enumerate(snap.hypotheses):
            base = f"world/hypotheses/k{k}"
            rec.log(f"{base}/completion", rr.Points3D(h.points, colors=colormap([h.w], 0.0, 1.0)[0], radii=0.001))
            colors = np.where(h.verified[:, None], np.array(GREEN, np.uint8), np.array(ORANGE, np.uint8))
            rec.log(f"{base}/affordance", rr.Points3D(h.affordance, colors=colors, radii=0.002))
            rec.log(f"scalars/hypotheses/k{k}/rho", rr.Scalars(h.rho))
            rec.log(f"scalars/hypotheses/k{k}/w", rr.Scalars(h.w))
        self._log_views(snap)
        self._log_grasps(snap)
        lines = [f"t={snap.t}: {snap.record.get('decision')} ({snap.record.get('termination') or 'view'}), "
                 f"H_t={snap.H_t:.3f}, k*={snap.k_star}"] + list(snap.record.get("notes") or [])
        rec.log("text/step", rr.TextDocument("\n".join(lines)))
        self.n_steps += 1
        self.seconds += time.perf_counter() - t0

    def _log_camera(self, entity: str, T: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> None:
        rr = self.rr
        self.rec.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self.rec.log(f"{entity}/image", rr.Pinhole(image_from_camera=K, resolution=[shape[1], shape[0]],
                                                   camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.05))

    def _log_boxes(self, boxes) -> None:
        rr = self.rr
        if not boxes:
            self.rec.log("world/occluders", rr.Clear(recursive=False))
            return
        quats = Rotation.from_matrix(np.stack([b.R for b in boxes])).as_quat()      # (B, 4) xyzw
        self.rec.log("world/occluders", rr.Boxes3D(centers=np.stack([b.center for b in boxes]),
                                                   sizes=np.stack([b.extent for b in boxes]),
                                                   quaternions=[rr.Quaternion(xyzw=q) for q in quats],
                                                   colors=(220, 120, 120), labels=[b.label for b in boxes]))

    def _log_views(self, snap: StepSnapshot) -> None:
        rr, views = self.rr, snap.views
        if views is None:
            self.rec.log("world/views", rr.Clear(recursive=True))
            return
        pos = views.candidates[:, :3, 3]
        colors = np.tile(np.array(GREY, np.uint8), (len(pos), 1))
        colors[views.feasible] = colormap(views.total)
        radii = np.full(len(pos), 0.006)
        radii[views.feasible] = 0.01
        self.rec.log("world/views/candidates", rr.Points3D(pos, colors=colors, radii=radii))
        if views.chosen is not None:
            self._log_camera("world/views/chosen", views.candidates[views.chosen], snap.observation.K,
                             snap.observation.shape)
        else:
            self.rec.log("world/views/chosen", rr.Clear(recursive=True))

    def _log_grasps(self, snap: StepSnapshot) -> None:
        rr, g = self.rr, snap.grasps
        if g is None:
            return
        if g.top:
            strips, labels, colors = [], [], []
            Qs = np.array([r.Q for r in g.top])
            for r, c in zip(g.top, colormap(Qs)):
                lines = gripper_lines(r.candidate.T_base_grasp, r.candidate.width)
                strips += lines
                colors += [c] * len(lines)
                labels += [f"Q={r.Q:.3f}{' on A' if r.terms.get('on_affordance') else ''}"] + [""] * (len(lines) - 1)
            self.rec.log("world/grasp/candidates", rr.LineStrips3D(strips, colors=colors, labels=labels, radii=0.0008))
        d = snap.decision
        if getattr(d, "ok", False) and d.T_base_grasp is not None:
            terms = {k: d.terms[k] for k in ("s", "phi_cen", "phi_near") if k in d.terms}
            label = f"Q={d.Q:.3f} " + " ".join(f"{k}={v:.3f}" for k, v in terms.items())
            self.rec.log("world/grasp/chosen", rr.LineStrips3D(gripper_lines(d.T_base_grasp, d.width), colors=RED,
                                                                radii=0.0015, labels=[label, "", ""]))
            self.rec.log("scalars/grasp/Q", rr.Scalars(float(d.Q)))
            for k, v in terms.items():
                self.rec.log(f"scalars/grasp/{k}", rr.Scalars(float(v)))
        self.rec.log("world/grasp/affordance", rr.Points3D(g.affordance, colors=GREEN, radii=0.0025))

    # ------------------------------------------------------------------ evaluation only
    def log_ground_truth(self, world, scene) -> None:
        """EVALUATION ONLY: the GT meshes of every object and the target's GT affordance, static,
        under ``eval/`` (poses at the time of the call)."""
        t0 = time.perf_counter()
        rr = self.rr
        for body in world.object_ids:
            m = world.model(body)
            mesh = m.mesh.copy()
            mesh.apply_transform(world.object_pose(body))
            role = "target" if body == scene.target_id else f"{m.category}_{body}"
            rgb = (np.asarray(m.rgba[:3]) * 255).astype(np.uint8)
            self.rec.log(f"eval/gt_mesh/{role}", rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                                                           albedo_factor=rgb), static=True)
        gt_affordance = world.affordance_points_world(scene.target_id)
        self.rec.log("eval/gt_affordance", rr.Points3D(gt_affordance, colors=(255, 0, 255), radii=0.0015), static=True)
        self.seconds += time.perf_counter() - t0

    def log_outcome(self, result) -> None:
        """EVALUATION ONLY: GS, FGS and the failure stage of an EpisodeResult, under ``eval/outcome``."""
        self.rec.log("eval/outcome", self.rr.TextDocument(
            f"GS={result.gs} FGS={result.fgs} steps={result.steps} failure: {result.failure_stage} "
            f"({result.failure_reason}); execution: {result.execution.get('reason', '-')}"), static=True)

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self._closed:
            self.rec.flush()
            self.rec.disconnect()
            self._closed = True

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

"""Scene inspection: ``atap scene show`` figure and ``atap scene stats`` o_aff and v_aff histograms."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atap.geometry.camera import project_to_pixels
from atap.geometry.transforms import look_at
from atap.eval.view_space import VAFF_BINS, v_aff_bin
from atap.sim.gt_visibility import OAFF_BINS, o_aff_bin


def third_person_pose(world, target_id: int, side: float = -1.0, distance: float = 0.55,
                      elevation_deg: float = 30.0) -> np.ndarray:
    """A figure camera ``distance`` m from the target, beside it (``side`` -1: from -y, +1: from +y,
    turned 25° toward the robot) and ``elevation_deg`` above the table, looking at it. Low enough to
    see under an overhanging occluder, and far enough to show the table's edge and the robot."""
    c = world.object_pose(target_id)[:3, 3].copy()
    c[2] = max(c[2], 0.03)
    az = np.deg2rad(115.0) * (1.0 if side > 0 else -1.0)        # from the side, 25° toward the robot
    el = np.deg2rad(elevation_deg)
    eye = c + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return look_at(eye, c)


def save_scene_figure(world, scene, out: str) -> None:
    """Initial view (RGB with the GT affordance: green = visible, red = occluded; depth; segmentation)
    and two third-person views from the target's sides (low, to see under overhangs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from atap.sim.gt_visibility import full_scene, visible_points

    obs = world.observe()
    aff = world.affordance_points_world(scene.target_id)
    pix, _, inside = project_to_pixels(aff, obs.K, obs.T_base_cam, obs.shape)
    vis = visible_points(aff, full_scene(world), obs.T_base_cam, obs.K, obs.shape)
    views = [world.render(third_person_pose(world, scene.target_id, side)) for side in (-1.0, 1.0)]
    fig, ax = plt.subplots(2, 3, figsize=(15, 7.2))
    ax = ax.ravel()
    ax[0].imshow(obs.rgb)
    hid = inside & ~vis
    ax[0].scatter(pix[hid, 1], pix[hid, 0], s=1, c="red", alpha=0.5)
    ax[0].scatter(pix[vis, 1], pix[vis, 0], s=1, c="lime", alpha=0.5)
    ax[0].set_title(f"initial view, GT affordance visible/occluded\no_aff={scene.o_aff:.2f} ({scene.o_aff_bin}), "
                    f"mode {getattr(scene, 'mode', '?')}")
    ax[1].imshow(obs.depth, cmap="viridis")
    ax[1].set_title("depth (m)")
    ax[2].imshow(obs.sim.segmentation, cmap="tab20", interpolation="nearest")
    ax[2].set_title(f"segmentation (target id {scene.target_id})")
    for k, (v, side) in enumerate(zip(views, ("-y", "+y"))):
        ax[3 + k].imshow(v.rgb)
        ax[3 + k].set_title(f"third-person view from {side}")
    ax[5].axis("off")
    summary = scene.summary()
    ax[5].text(0.0, 1.0, "\n".join(f"{k}: {v}" for k, v in summary.items()), va="top", family="monospace",
               fontsize=9, transform=ax[5].transAxes)
    for a in ax[:5]:
        a.axis("off")
    fig.suptitle(f"{scene.task.task_id} seed {scene.seed}: \"{scene.task.instruction}\"")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


@dataclass
class OcclusionStats:
    """o_aff and v_aff values over seeds of one task, with their bins, the occlusion modes, resampling
    attempts, rejection reasons and sampling times."""

    task: str
    seeds: list[int]
    o_aff: list[float]
    attempts: list[int] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    seconds: list[float] = field(default_factory=list)
    v_aff: list[float] = field(default_factory=list)

    def counts(self, measure: str = "o_aff") -> dict[str, int]:
        """{bin: count} of ``measure`` ("o_aff" or "v_aff")."""
        bins, name = (OAFF_BINS, o_aff_bin) if measure == "o_aff" else (VAFF_BINS, v_aff_bin)
        c = {b: 0 for b in bins}
        for v in getattr(self, measure):
            c[name(v)] += 1
        return c

    def mode_counts(self, measure: str = "o_aff") -> dict[str, dict[str, int]]:
        """mode -> {bin of ``measure``: count}."""
        bins, name = (OAFF_BINS, o_aff_bin) if measure == "o_aff" else (VAFF_BINS, v_aff_bin)
        out: dict[str, dict[str, int]] = {}
        for m, v in zip(self.modes, getattr(self, measure)):
            out.setdefault(m, {b: 0 for b in bins})[name(v)] += 1
        return out

    def _histogram(self, measure: str, bins: dict) -> list[str]:
        values = getattr(self, measure)
        n = len(values)
        hist, edges = np.histogram(values, bins=10, range=(0.0, 1.0))
        lines = [f"{measure} over {n} scenes of {self.task} (seeds {self.seeds[0]}-{self.seeds[-1]})"]
        for h, lo, hi in zip(hist, edges[:-1], edges[1:]):
            lines.append(f"  [{lo:.1f}, {hi:.1f}) {'#' * int(h):<40s} {h}")
        for b, k in self.counts(measure).items():
            lo, hi = bins[b]
            lines.append(f"  {b:9s} [{lo:.2f}, {min(hi, 1.0):.2f}{']' if hi > 1 else ')'}: {k:4d}  ({100 * k / max(n, 1):.0f}%)")
        for m, c in sorted(self.mode_counts(measure).items()):
            lines.append(f"  mode {m:6s} {sum(c.values()):4d} scenes: " + ", ".join(f"{b} {k}" for b, k in c.items()))
        lines.append(f"  mean {measure} {np.mean(values):.3f}")
        return lines

    def format(self) -> str:
        lines = self._histogram("o_aff", OAFF_BINS)
        if self.v_aff:
            lines += self._histogram("v_aff", VAFF_BINS)
        lines.append(f"  mean resampling attempts {np.mean(self.attempts):.2f}")
        if self.rejected:
            lines.append("  rejected draws: " + ", ".join(f"{r} {k}" for r, k in sorted(self.rejected.items())))
        if self.seconds:
            lines.append(f"  sampling time {np.mean(self.seconds):.2f} s per scene (max {np.max(self.seconds):.1f} s)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"task": self.task, "seeds": self.seeds, "o_aff": self.o_aff, "attempts": self.attempts,
                "modes": self.modes, "rejected": self.rejected, "seconds": self.seconds,
                "counts": self.counts(), "mode_counts": self.mode_counts(), "v_aff": self.v_aff,
                "v_aff_counts": self.counts("v_aff") if self.v_aff else {},
                "v_aff_mode_counts": self.mode_counts("v_aff") if self.v_aff else {}}


def occlusion_stats(task: str, seeds: list[int], objects_file: str | None = None, progress: bool = True,
                    scene_cache: str | None = None, planner=None, sim=None) -> OcclusionStats:
    """Sample each seed's scene of ``task`` in the world ``sim`` (SimConfig; defaults when None) and collect
    o_aff, v_aff (for ``planner``'s candidates; default PlannerConfig), modes, attempts and timings
    (sampling only; with ``scene_cache``, cached draws)."""
    import time

    from tqdm import tqdm

    from atap.eval.view_space import view_space_exposure
    from atap.sim.scenes import sample_scene
    from atap.sim.sim_config import SimConfig

    sim = SimConfig() if sim is None else sim

    stats = OcclusionStats(task, list(seeds), [], [])
    for seed in tqdm(seeds, desc=f"scenes {task}", disable=not progress):
        t0 = time.perf_counter()
        world, scene = sample_scene(task, seed, sim.world, sim.scene, objects_file, sim.execution,
                                    cache_dir=scene_cache)
        stats.seconds.append(time.perf_counter() - t0)
        try:
            stats.v_aff.append(view_space_exposure(world, scene.target_id, planner).v_aff)
        finally:
            world.close()
        stats.o_aff.append(float(scene.o_aff))
        stats.attempts.append(scene.attempt + 1)
        stats.modes.append(scene.mode)
        for r, k in scene.rejected.items():
            stats.rejected[r] = stats.rejected.get(r, 0) + k
    return stats

"""Scene inspection: ``atap scene show`` figure and ``atap scene stats`` o_aff histogram."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atap.geometry.camera import project_to_pixels
from atap.geometry.transforms import look_at
from atap.sim.gt_visibility import OAFF_BINS, o_aff_bin


def third_person_pose(world, target_id: int) -> np.ndarray:
    """A camera 0.7 m away, in front of and above the target, looking at it (for figures)."""
    c = world.object_pose(target_id)[:3, 3]
    return look_at(c + np.array([0.45, -0.35, 0.45]), c)


def save_scene_figure(world, scene, out: str) -> None:
    """RGB, depth, segmentation and GT affordance overlay from the initial view + a third-person view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = world.observe()
    aff = world.affordance_points_world(scene.target_id)
    pix, _, inside = project_to_pixels(aff, obs.K, obs.T_base_cam, obs.shape)
    third = world.render(third_person_pose(world, scene.target_id))
    fig, ax = plt.subplots(1, 4, figsize=(18, 3.8))
    ax[0].imshow(obs.rgb)
    ax[0].scatter(pix[inside, 1], pix[inside, 0], s=1, c="red", alpha=0.5)
    ax[0].set_title(f"initial view + GT affordance (o_aff={scene.o_aff:.2f}, {scene.o_aff_bin})")
    ax[1].imshow(obs.depth, cmap="viridis")
    ax[1].set_title("depth (m)")
    ax[2].imshow(obs.sim.segmentation, cmap="tab20")
    ax[2].set_title(f"segmentation (target id {scene.target_id})")
    ax[3].imshow(third.rgb)
    ax[3].set_title("third-person view")
    for a in ax:
        a.axis("off")
    fig.suptitle(f"{scene.task.task_id} seed {scene.seed}: \"{scene.task.instruction}\"")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


@dataclass
class OcclusionStats:
    """o_aff values over seeds of one task, with the paper's bins."""

    task: str
    seeds: list[int]
    o_aff: list[float]
    attempts: list[int] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        c = {b: 0 for b in OAFF_BINS}
        for v in self.o_aff:
            c[o_aff_bin(v)] += 1
        return c

    def format(self) -> str:
        n = len(self.o_aff)
        hist, edges = np.histogram(self.o_aff, bins=10, range=(0.0, 1.0))
        lines = [f"o_aff over {n} scenes of {self.task} (seeds {self.seeds[0]}-{self.seeds[-1]})"]
        for h, lo, hi in zip(hist, edges[:-1], edges[1:]):
            lines.append(f"  [{lo:.1f}, {hi:.1f}) {'#' * int(h):<40s} {h}")
        for b, k in self.counts().items():
            lo, hi = OAFF_BINS[b]
            lines.append(f"  {b:9s} [{lo:.1f}, {min(hi, 1.0):.1f}{']' if hi > 1 else ')'}: {k:4d}  ({100 * k / max(n, 1):.0f}%)")
        lines.append(f"  mean o_aff {np.mean(self.o_aff):.3f}; mean resampling attempts {np.mean(self.attempts):.2f}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"task": self.task, "seeds": self.seeds, "o_aff": self.o_aff, "attempts": self.attempts,
                "counts": self.counts()}


def occlusion_stats(task: str, seeds: list[int], objects_file: str | None = None, progress: bool = True) -> OcclusionStats:
    """Sample each seed's scene of ``task`` and collect o_aff."""
    from tqdm import tqdm

    from atap.sim.scenes import sample_scene

    stats = OcclusionStats(task, list(seeds), [], [])
    for seed in tqdm(seeds, desc=f"scenes {task}", disable=not progress):
        world, scene = sample_scene(task, seed, objects_file=objects_file)
        stats.o_aff.append(float(scene.o_aff))
        stats.attempts.append(scene.attempt + 1)
        world.close()
    return stats

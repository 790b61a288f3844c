"""The ``"sim"`` mask provider: the simulator's segmentation image as target masks (the "perfect masks"
ablation; a stand-in for an open-vocabulary detector that names objects by category)."""

from __future__ import annotations

import numpy as np

from atap.errors import PerceptionError
from atap.observation import Observation
from atap.perception.types import SceneMasks, TaskSpec

#: Labels that are scene structure, never a target or an occluder object.
STRUCTURE_LABELS = ("table", "support", "robot", "plane", "floor", "ground")



class SimSegmentationMasks:
    """Masks from ``obs.sim`` (registry id ``"sim"``): a stand-in for an open-vocabulary detector.

    The target is the body whose label equals ``task.target_category``. With several such bodies,
    the one covering most pixels in the first frame where any is visible is chosen and then
    tracked by body id in later frames (until :meth:`reset` or a task with another category).
    Non-target masks: every other labelled visible body except ``exclude_labels``; unlabelled
    bodies (not "detected") are ignored. Segmentation values with PyBullet's link bits
    (id + ((link + 1) << 24)) are decoded to the body id.
    """

    id = "sim"

    def __init__(self, exclude_labels: tuple[str, ...] | list[str] = STRUCTURE_LABELS) -> None:
        self.exclude_labels = frozenset(str(x).strip().lower() for x in exclude_labels)
        self._target_id: int | None = None
        self._category: str | None = None

    @property
    def target_id(self) -> int | None:
        """Body id of the tracked target, or None before it was first seen."""
        return self._target_id

    def config(self) -> dict:
        return {"kind": self.id, "exclude_labels": sorted(self.exclude_labels)}

    def reset(self) -> None:
        """Forget the tracked target (start of an episode)."""
        self._target_id = None
        self._category = None

    def masks(self, obs: Observation, task: TaskSpec) -> SceneMasks:
        """SceneMasks of ``obs`` for ``task``; empty target mask when the target is not visible."""
        if obs.sim is None:
            raise PerceptionError(
                "mask provider 'sim' needs simulator segmentation (obs.sim is None); "
                "on real data use the 'geometric' mask provider")
        seg = np.asarray(obs.sim.segmentation)
        if seg.shape != tuple(np.shape(obs.depth)):
            raise PerceptionError(f"segmentation shape {seg.shape} differs from depth shape {np.shape(obs.depth)}")
        seg = np.where(seg >= 0, seg.astype(np.int64) & ((1 << 24) - 1), -1)
        labels = {int(k): str(v).strip().lower() for k, v in obs.sim.labels.items()}
        category = task.target_category.strip().lower()
        if category != self._category:
            self._target_id, self._category = None, category

        ids, counts = np.unique(seg[seg >= 0], return_counts=True)
        if self._target_id is None:
            cand = [(c, i) for i, c in zip(ids.tolist(), counts.tolist()) if labels.get(i) == category]
            if cand:
                self._target_id = max(cand, key=lambda ci: (ci[0], -ci[1]))[1]  # most pixels, then lowest id
        target = seg == self._target_id if self._target_id is not None else np.zeros(seg.shape, bool)
        others, other_labels = [], []
        for i in ids.tolist():
            lab = labels.get(i)
            if i == self._target_id or lab is None or lab in self.exclude_labels:
                continue
            others.append(seg == i)
            other_labels.append(lab)
        return SceneMasks(target=target, others=others, other_labels=other_labels)

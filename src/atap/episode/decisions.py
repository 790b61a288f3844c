"""What a session answers: look from here next, or grasp here (with the reasons)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


@dataclass
class NextView:
    """Move the camera to T_base_cam (4, 4) and call ``session.step(new_obs)``.

    scores: the chosen view's NBV terms (ΔH, q̄, c_move, total, q_ver per hypothesis) and the
    number of candidates / feasible candidates.
    """

    T_base_cam: np.ndarray
    scores: dict = field(default_factory=dict)
    step: int = 0

    kind = "view"

    def to_dict(self) -> dict:
        return {"decision": self.kind, "step": self.step, "T_base_cam": _jsonable(self.T_base_cam),
                "scores": _jsonable(self.scores)}


@dataclass
class GraspDecision:
    """Execute the grasp T_base_grasp (4, 4, atap.robot grasp frame) with opening ``width``.

    Q and terms: the paper's Q(g) = λ1 s_AG + λ2 φ_cen + λ3 φ_near and its terms.
    affordance_source: "verified" (A_ver = S^(k*)), "best-hypothesis" (nothing verified: A^(k*)
    predicted affordance used — a recorded fallback), "none" (no affordance: grasp quality only),
    or a baseline's own source: "imagined" (atap-no-active), "visible-affordance" / "visible-target"
    (fixed-view), "grounded" (semantic-nbv), "oracle-gt" (oracle-nbv), "gt-mesh" (gt-grasp).
    ok False means no grasp could be selected; ``reason`` says why.
    """

    T_base_grasp: np.ndarray | None
    width: float
    Q: float
    terms: dict = field(default_factory=dict)
    affordance_source: str = "verified"
    ok: bool = True
    reason: str = ""
    step: int = 0
    termination: str = ""

    kind = "grasp"

    def to_dict(self) -> dict:
        return {"decision": self.kind, "step": self.step, "ok": self.ok, "reason": self.reason,
                "termination": self.termination,
                "T_base_grasp": None if self.T_base_grasp is None else _jsonable(self.T_base_grasp),
                "width": float(self.width), "Q": float(self.Q), "terms": _jsonable(self.terms),
                "affordance_source": self.affordance_source}

"""A grasp-success model learned from simulated executions: p(hold | the generator's perceived terms).

AnyGrasp's quality head is learned from grasps executed (or annotated) on many scenes. Its offline
stand-in here is a logistic regression over what the single-view generator measures from perceived
points only, fitted on dev-scene executions (``benchmarks/bench_grasp_outcomes.py`` rows, labelled
by physics; ``benchmarks/fit_grasp_success.py`` fits it, as GPD fits its classifier on labelled
simulated grasps). With ``SingleViewConfig.success_model`` set, a candidate's quality s is

    s = σ(β₀ + Σ_f β_f (x_f − μ_f) / σ_f),   x = :data:`FEATURES` of the candidate,

instead of the hand-weighted sum. The model is a JSON file: feature names, μ, σ, β, and how it was fitted.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy.optimize import minimize

from atap.errors import ConfigError

FEATURES = ("q_known", "q_support", "q_head", "q_narrow", "q_antipodal", "q_overlap", "n_support", "overlap",
            "width", "tilt_deg", "closing_z", "imagined_contacts")
"""Per candidate: the generator's terms (``GraspCandidate.info``), its width (m), the approach's tilt from
straight down (deg) and |z| of the closing axis (how far it leaves the horizontal)."""

MODELS_DIR = Path(__file__).with_name("models")
"""Packaged models: ``success_model="NAME"`` loads ``MODELS_DIR/NAME.json``."""


def pose_features(T_base_grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tilt_deg (G,), closing_z (G,)) of (G, 4, 4) grasp frames (+z approach, +y closing)."""
    T = np.asarray(T_base_grasp, float).reshape(-1, 4, 4)
    return np.degrees(np.arccos(np.clip(-T[:, 2, 2], -1.0, 1.0))), np.abs(T[:, 2, 1])


def feature_matrix(columns: Mapping[str, Any]) -> np.ndarray:
    """(G, F) float matrix of :data:`FEATURES` from a mapping name -> (G,) values."""
    missing = [f for f in FEATURES if f not in columns]
    if missing:
        raise ConfigError(f"grasp-success features missing: {missing}; they come from the single-view generator")
    return np.stack([np.asarray(columns[f], float).reshape(-1) for f in FEATURES], axis=1)


@dataclass(frozen=True)
class GraspSuccessModel:
    """Logistic regression on standardised :data:`FEATURES`; ``meta`` says how it was fitted."""

    features: tuple[str, ...]
    mean: tuple[float, ...]
    scale: tuple[float, ...]
    coef: tuple[float, ...]
    intercept: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if tuple(self.features) != FEATURES:
            raise ConfigError(f"grasp-success model features {list(self.features)} differ from this code's "
                              f"{list(FEATURES)}; refit it with benchmarks/fit_grasp_success.py")
        n = len(FEATURES)
        if not (len(self.mean) == len(self.scale) == len(self.coef) == n) or min(self.scale) <= 0:
            raise ConfigError("grasp-success model: mean, scale and coef need one value per feature, scale > 0")

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(G,) p(success) for the (G, F) feature matrix X."""
        z = (np.asarray(X, float) - np.asarray(self.mean)) / np.asarray(self.scale)
        return 1.0 / (1.0 + np.exp(-(z @ np.asarray(self.coef) + self.intercept)))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1) + "\n")

    @classmethod
    def load(cls, name_or_path: str) -> "GraspSuccessModel":
        """A packaged model by name (``MODELS_DIR/NAME.json``) or a JSON file path."""
        path = Path(name_or_path)
        if not path.suffix:
            path = MODELS_DIR / f"{name_or_path}.json"
        if not path.is_file():
            known = sorted(p.stem for p in MODELS_DIR.glob("*.json"))
            raise ConfigError(f"grasp-success model {name_or_path!r} not found (packaged: {known}, or a .json path)")
        d = json.loads(path.read_text())
        return cls(tuple(d["features"]), tuple(d["mean"]), tuple(d["scale"]), tuple(d["coef"]),
                   float(d["intercept"]), dict(d.get("meta", {})))


def fit_logistic(X: np.ndarray, y: np.ndarray, l2: float = 1.0, meta: dict | None = None) -> GraspSuccessModel:
    """L2-regularised logistic regression of labels y (N,) in {0, 1} on features X (N, F) (L-BFGS)."""
    X, y = np.asarray(X, float), np.asarray(y, float)
    if len(X) < 10 or len(np.unique(y)) < 2:
        raise ConfigError(f"fit_logistic needs >= 10 rows with both outcomes, got {len(X)} rows, labels {np.unique(y)}")
    mu, sd = X.mean(axis=0), X.std(axis=0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    Z = (X - mu) / sd

    def loss(w):
        z = Z @ w[1:] + w[0]
        nll = np.sum(np.logaddexp(0.0, z) - y * z)
        p = 1.0 / (1.0 + np.exp(-z))
        grad = np.concatenate([[np.sum(p - y)], Z.T @ (p - y)]) + np.concatenate([[0.0], 2 * l2 * w[1:]])
        return nll + l2 * np.sum(w[1:] ** 2), grad

    w = minimize(loss, np.zeros(Z.shape[1] + 1), jac=True, method="L-BFGS-B").x
    return GraspSuccessModel(FEATURES, tuple(mu.tolist()), tuple(sd.tolist()), tuple(w[1:].tolist()), float(w[0]),
                             dict(meta or {}, l2=l2, n_rows=int(len(y)), success_rate=float(y.mean())))

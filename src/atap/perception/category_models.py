"""Category models of the parametric shape prior: canonical part templates, their fit, prior draws.

Each model has ``part_names``, a category ``prior`` {parameter: (mean, std)} and
* ``build(params)`` → vertices (V, 3), faces (F, 3), face part labels (F,) in the canonical frame;
* ``fit(P, support, free_space, rng, support_tree)`` → one ``_Fit`` per plausible pose family: the
  parameters the partial cloud P (N, 3) constrains, the canonical → base pose guess (4, 4), the
  sweep pivot (3,) and the family name;
* ``draw(params, rng)`` → params with the unconstrained ones redrawn from the prior.

Canonical frames (z up when resting, metres):
* mug: axis z, bottom centre at the origin, handle towards +x;
* knife / scissors: long axis x with the affordance part (handle / loops) towards −x, thickness z,
  bounding-box centre of the bottom face at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atap.errors import PerceptionError
from atap.geometry.transforms import make_T
from atap.perception.cloud import FreeSpace
from atap.perception.completion_mesh import concat, prism, revolve, tube


# --------------------------------------------------------------------------------------------
# Fitting helpers.

def ransac_circle(xy: np.ndarray, tol: float, rng: np.random.Generator, n_iter: int = 128,
                  r_range: tuple[float, float] = (0.015, 0.09)) -> tuple[np.ndarray, float, np.ndarray]:
    """Robust circle fit to (N, 2) points: centre (2,), radius, inlier mask (N,).

    Vectorised RANSAC over ``n_iter`` 3-point samples (radii outside ``r_range`` rejected), then an
    algebraic (Kåsa) least-squares refit on the inliers.
    """
    n = len(xy)
    if n < 3:
        raise PerceptionError(f"circle fit needs >= 3 points, got {n}")
    idx = rng.integers(0, n, size=(n_iter, 3))
    a, b, c = xy[idx[:, 0]], xy[idx[:, 1]], xy[idx[:, 2]]
    d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    ok = np.abs(d) > 1e-12
    d = np.where(ok, d, 1.0)
    sa, sb, sc = (a ** 2).sum(1), (b ** 2).sum(1), (c ** 2).sum(1)
    ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
    uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    cen = np.stack([ux, uy], 1)
    rad = np.linalg.norm(a - cen, axis=1)
    ok &= (rad >= r_range[0]) & (rad <= r_range[1])
    res = np.abs(np.linalg.norm(xy[None] - cen[:, None], axis=2) - rad[:, None])
    score = np.where(ok, (res < tol).sum(1), -1)
    if score.max() < 3:
        # degenerate (collinear / too few points): centroid and mean distance
        c0 = xy.mean(0)
        r0 = float(np.clip(np.linalg.norm(xy - c0, axis=1).mean(), *r_range))
        return c0, r0, np.ones(n, bool)
    best = int(np.argmax(score))
    inl = res[best] < tol
    p = xy[inl]
    A = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(A, (p ** 2).sum(1), rcond=None)
    c1 = sol[:2]
    r1 = float(np.sqrt(max(sol[2] + c1 @ c1, 1e-12)))
    if not (r_range[0] <= r1 <= r_range[1]) or np.linalg.norm(c1 - cen[best]) > 2 * tol + 0.01:
        c1, r1 = cen[best], float(rad[best])
    inl = np.abs(np.linalg.norm(xy - c1, axis=1) - r1) < tol
    return c1, r1, inl


# --------------------------------------------------------------------------------------------
# Category models.

@dataclass(frozen=True)
class _Fit:
    """A fitted parameter set and its pose guess."""

    params: dict
    T_base_canon: np.ndarray
    pivot: np.ndarray
    family: str
    fallback: str = ""
    """Non-empty when the fit is a stand-in, not fitted to the points: what was used instead."""


class MugModel:
    """Mug: tapered hollow body (part "body") + D-shaped handle (part "handle")."""

    part_names = ("body", "handle")
    #: category prior (mean, std) of parameters a partial view leaves unconstrained.
    prior = {
        "radius": (0.042, 0.006), "height": (0.10, 0.015), "taper": (1.0, 0.03),
        "wall": (0.004, 0.0), "bottom": (0.006, 0.0),
        "handle_reach": (0.028, 0.004),    # body surface → outer handle centreline (m)
        "handle_top": (0.78, 0.05),        # upper attachment height / body height
        "handle_bottom": (0.28, 0.05),     # lower attachment height / body height
        "handle_width": (0.0125, 0.0015),  # tangential (y) extent of the grip bar (m)
        "handle_thickness": (0.010, 0.0015),  # in-plane thickness of the grip bar (m)
    }

    def build(self, q: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rb, h = q["radius"], q["height"]
        rt = rb * q["taper"]
        t, tb = q["wall"], q["bottom"]
        prof = np.array([[0.0, 0.0], [rb, 0.0], [rt, h], [rt - t, h], [rb - t, tb], [0.0, tb]])
        Vb, Fb = revolve(prof, n_seg=48)
        zt, zb = q["handle_top"] * h, q["handle_bottom"] * h
        def r_at(z: float) -> float:
            return rb + (rt - rb) * z / h
        reach = q["handle_reach"]
        rc = min(0.35 * reach, 0.45 * (zt - zb))
        x_out = max(r_at(zt), r_at(zb)) + reach
        # D-shaped path in the xz plane: upper arm out, rounded corner, bar down, corner, lower arm in
        n_arm, n_c, n_bar = 6, 6, 10
        up = np.column_stack([np.linspace(r_at(zt) - t / 2, x_out - rc, n_arm), np.full(n_arm, zt)])
        a1 = np.linspace(np.pi / 2, 0.0, n_c + 1)[1:]
        c1 = np.column_stack([x_out - rc + rc * np.cos(a1), zt - rc + rc * np.sin(a1)])
        bar = np.column_stack([np.full(n_bar, x_out), np.linspace(zt - rc, zb + rc, n_bar + 2)[1:-1]])
        a2 = np.linspace(0.0, -np.pi / 2, n_c + 1)[:-1]
        c2 = np.column_stack([x_out - rc + rc * np.cos(a2), zb + rc + rc * np.sin(a2)])
        lo = np.column_stack([np.linspace(x_out - rc, r_at(zb) - t / 2, n_arm), np.full(n_arm, zb)])
        xz = np.concatenate([up, c1, bar, c2, lo])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xz, axis=0), axis=1) > 1e-6])
        xz = xz[keep]
        path = np.column_stack([xz[:, 0], np.zeros(len(xz)), xz[:, 1]])
        Vh, Fh = tube(path, a=q["handle_thickness"] / 2, b=q["handle_width"] / 2, plane_normal=[0, 1, 0])
        return concat([(Vb, Fb, 0), (Vh, Fh, 1)])

    def fit(self, P: np.ndarray, support: float, fs: FreeSpace | None, rng: np.random.Generator,
            support_tree=None) -> list[_Fit]:
        """Upright and/or lying-on-side fits of body radius, height and pose."""
        q0 = {k: v[0] for k, v in self.prior.items()}
        zt = float(np.percentile(P[:, 2], 99.5))
        fits: list[_Fit] = []
        band = P[P[:, 2] > zt - 0.02]
        if len(band) < 8:
            band = P
        cen, rad, inl = ransac_circle(band[:, :2], tol=0.004, rng=rng)
        frac_up = float(inl.mean())
        height = zt - support
        if frac_up >= 0.35 and height > 0.02:
            rr = np.linalg.norm(band[inl, :2] - cen, axis=1)
            r_out = float(np.clip(np.percentile(rr, 95) + 0.0005, 0.015, 0.09))
            if fs is not None:
                r_out = self._shrink_to_free_space(cen, r_out, support, height, fs, support_tree)
            q = dict(q0, radius=r_out, height=float(height))
            fits.append(_Fit(q, make_T(np.eye(3), [cen[0], cen[1], support]), np.array([0.0, 0.0, height / 2]),
                             "upright"))
        # lying on its side: the axis is the horizontal direction whose cross-section's upper
        # envelope (max z per 3 mm bin across it) is best a circle resting on the support
        # (36 directions, 5° apart; the handle is a RANSAC outlier)
        if frac_up < 0.7 and len(P) >= 8:
            lying = self._fit_lying(P, support, rng)
            if lying is not None:
                r, h, mid, u = lying
                ex, ez = np.array([0.0, 0.0, 1.0]), u
                R = np.column_stack([ex, np.cross(ez, ex), ez])
                pivot = np.array([0.0, 0.0, h / 2])
                t = np.array([mid[0], mid[1], support + r]) - R @ pivot
                fits.append(_Fit(dict(q0, radius=r, height=h), make_T(R, t), pivot, "lying"))
        if not fits:  # fall back to the prior mean, upright at the footprint centre
            c = P[:, :2].mean(0)
            q = dict(q0, height=float(max(height, 0.03)))
            fits.append(_Fit(q, make_T(np.eye(3), [c[0], c[1], support]), np.array([0.0, 0.0, q["height"] / 2]),
                             "upright", fallback="no upright or lying fit to the observed points; the prior mean, "
                                                "upright at the footprint centre"))
        return fits

    @staticmethod
    def _fit_lying(P: np.ndarray, support: float, rng: np.random.Generator, n_dir: int = 36):
        """(radius, length, axis-midpoint xy (2,), axis direction (3,)) of a lying body, or None."""
        c0 = P[:, :2].mean(0)
        xy = P[:, :2] - c0
        best = None
        for th in np.pi * np.arange(n_dir) / n_dir:
            u = np.array([np.cos(th), np.sin(th)])
            v = np.array([-u[1], u[0]])
            su, sv = xy @ u, xy @ v
            bins = np.floor(sv / 0.003).astype(np.int64)
            order = np.lexsort((-P[:, 2], bins))
            first = order[np.concatenate([[True], np.diff(bins[order]) != 0])]
            if len(first) < 6:
                continue
            env = np.column_stack([sv[first], P[first, 2]])
            (cv, cz), r, inl = ransac_circle(env, tol=0.003, rng=rng, n_iter=64)
            lo_u, hi_u = np.percentile(su, [0.5, 99.5])
            if abs(cz - (support + r)) > 0.008 or hi_u - lo_u < 0.04 or inl.mean() < 0.6:
                continue
            score = inl.mean()
            if best is None or score > best[0]:
                mid = c0 + u * 0.5 * (lo_u + hi_u) + v * cv
                best = (score, float(np.clip(r + 0.0005, 0.015, 0.09)), float(np.clip(hi_u - lo_u, 0.04, 0.2)),
                        mid, np.array([u[0], u[1], 0.0]))
        return None if best is None else best[1:]

    @staticmethod
    def _shrink_to_free_space(cen, r, support, height, fs: FreeSpace, support_tree, max_frac=0.05) -> float:
        """Shrink the body radius (5% steps, ≤ 4) while > max_frac of its wall is in observed free space."""
        phi = np.linspace(0, 2 * np.pi, 36, endpoint=False)
        zz = support + height * np.linspace(0.15, 0.95, 6)
        for _ in range(5):
            ring = np.stack(np.broadcast_arrays(cen[0] + r * np.cos(phi)[:, None], cen[1] + r * np.sin(phi)[:, None],
                                                zz[None, :]), -1).reshape(-1, 3)
            bad = fs.conflict(ring, margin=0.01)
            if support_tree is not None:
                d, _ = support_tree.query(ring, distance_upper_bound=0.01)
                bad &= ~np.isfinite(d)
            if bad.mean() <= max_frac:
                break
            r *= 0.95
        return float(r)

    def draw(self, q: dict, rng: np.random.Generator) -> dict:
        """Redraw the unconstrained (handle) parameters from the prior."""
        out = dict(q)
        for k in ("handle_reach", "handle_top", "handle_bottom", "handle_width", "handle_thickness"):
            m, s = self.prior[k]
            out[k] = float(m + s * np.clip(rng.standard_normal(), -2, 2))
        return out


def _flat_pose(P: np.ndarray, support: float) -> tuple[np.ndarray, float, float, float, np.ndarray]:
    """PCA footprint of a flat object: centre xy (2,), length, width, thickness, long axis u (3,)."""
    c0 = P[:, :2].mean(0)
    xy = P[:, :2] - c0
    evals, evecs = np.linalg.eigh(xy.T @ xy / max(len(xy), 1))
    u = np.array([evecs[0, 1], evecs[1, 1], 0.0])
    v = np.array([-u[1], u[0], 0.0])
    su, sv = xy @ u[:2], xy @ v[:2]
    lo_u, hi_u = np.percentile(su, [0.5, 99.5])
    lo_v, hi_v = np.percentile(sv, [0.5, 99.5])
    c = c0 + u[:2] * (lo_u + hi_u) / 2 + v[:2] * (lo_v + hi_v) / 2
    thick = float(np.percentile(P[:, 2], 99.5) - support)
    return c, float(hi_u - lo_u), float(hi_v - lo_v), thick, u


def _flat_T(c: np.ndarray, u: np.ndarray, support: float, x_obs: float = 0.0) -> np.ndarray:
    """Canonical → base pose of a flat tool whose canonical point (x_obs, 0, 0) lies at footprint centre c."""
    ez = np.array([0.0, 0.0, 1.0])
    return make_T(np.column_stack([u, np.cross(ez, u), ez]), [c[0] - u[0] * x_obs, c[1] - u[1] * x_obs, support])


def _hidden_reach(c: np.ndarray, u: np.ndarray, start: float, z: float, half_width: float, max_reach: float,
                  fs: FreeSpace | None, step: float = 0.005, margin: float = 0.005) -> float:
    """How far (m) a tool may extend unseen along u (3,) beyond footprint offset ``start`` from centre c (2,),
    at height z: up to the first step where some frame saw at least two of three samples across its width
    unobstructed (measured depth beyond the sample − margin: nothing in front hid it, so a part there would
    have been seen), capped at max_reach; max_reach without frames."""
    if fs is None or max_reach <= 0:
        return max(max_reach, 0.0)
    s = np.arange(step, max_reach + 1e-9, step)
    v = np.array([-u[1], u[0]])
    off = np.array([-half_width, 0.0, half_width])
    xy = c[None, None] + (start + s)[:, None, None] * u[None, None, :2] + off[None, :, None] * v[None, None]
    pts = np.concatenate([xy, np.full(xy.shape[:2] + (1,), z)], axis=2)
    seen = fs.conflict(pts, -margin).sum(1) >= 2          # z < D + margin: the view reached the sample
    return float(s[np.argmax(seen)] - step) if seen.any() else float(max_reach)


def flat_fits(q: dict, c: np.ndarray, u: np.ndarray, support: float, observed_length: float,
              length_prior: tuple[float, float], truncation_sigma: float | None, fs: FreeSpace | None = None,
              blade_top: float = 0.6) -> list[_Fit]:
    """Pose families of a flat tool with fitted parameters q and footprint (centre c (2,), long axis u (3,)).

    "flat": the observed footprint is the whole tool (q["length"] as fitted). When the observed length is
    shorter than the prior mean − ``truncation_sigma`` std, the view may be cut off by an occluder or the
    image border, so the tool is also placed with the observed part at one end and the rest hidden beyond
    it, on either side (±u) and with either end observed: "flat: +x hidden" (the observed part is the
    canonical −x end, the handle / loops) and "flat: -x hidden" (the observed part is the blade end). The
    hidden part reaches only as far as something hid it from every frame (:func:`_hidden_reach`, tested at
    its top: the full thickness for the −x end, ``blade_top`` × thickness for the blade), and the tool is
    at most the prior mean long (registration's scale may stretch it). The registration sweep pivots
    about the observed part's centre."""
    th = q["thickness"]
    fits = [_Fit(q, _flat_T(c, u, support), np.array([0.0, 0.0, th / 2]), "flat")]
    mean, std = length_prior
    if truncation_sigma is None or observed_length >= mean - truncation_sigma * std:
        return fits
    for side in (1.0, -1.0):
        us = side * u
        for sign, family, top in ((-1.0, "flat: +x hidden", blade_top), (1.0, "flat: -x hidden", 1.0)):
            reach = _hidden_reach(c, us, observed_length / 2, support + top * th, q["width"] / 4,
                                  mean - observed_length, fs)
            if reach < 0.02:
                continue                                   # the views show the tool ends here
            L = observed_length + reach
            x_obs = sign * reach / 2                        # observed centre, in canonical x, from the tool's centre
            # the observed part sits at the −x end (sign −1) with the rest along +x = us, or the reverse
            R_u = us if sign < 0 else -us
            fits.append(_Fit(dict(q, length=float(L)), _flat_T(c, R_u, support, x_obs),
                             np.array([x_obs, 0.0, th / 2]), f"{family} ({'+' if side > 0 else '-'}u)"))
    return fits


class KnifeModel:
    """Knife: rounded-rectangle handle prism (part "handle") + thin tapered blade ("blade")."""

    part_names = ("blade", "handle")
    max_thickness = 0.025  #: thickest plausible knife handle (m); bounds the support height estimate
    blade_top = 0.55       #: top of the blade / thickness (canonical z; see :func:`flat_fits`)
    prior = {
        "length": (0.24, 0.03), "handle_frac": (0.42, 0.04), "width": (0.026, 0.004),
        "handle_width_ratio": (0.8, 0.08), "thickness": (0.018, 0.003), "blade_thickness": (0.002, 0.0),
    }

    def __init__(self, truncation_sigma: float | None = 1.0) -> None:
        self.truncation_sigma = truncation_sigma   #: see :func:`flat_fits`

    def build(self, q: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        L, w = q["length"], q["width"]
        Lh = q["handle_frac"] * L
        Lb = L - Lh
        wh = q["handle_width_ratio"] * w
        th = q["thickness"]
        x0 = -L / 2  # bounding box centred at x = 0
        # rounded rectangle handle (convex), x in [x0, x0 + Lh]
        rr = min(wh / 2, 0.008)
        ang = np.linspace(0, np.pi / 2, 5)
        corners = []
        for cx, cy, a0 in ((x0 + Lh - rr, wh / 2 - rr, 0.0), (x0 + rr, wh / 2 - rr, np.pi / 2),
                           (x0 + rr, -wh / 2 + rr, np.pi), (x0 + Lh - rr, -wh / 2 + rr, 1.5 * np.pi)):
            corners.append(np.column_stack([cx + rr * np.cos(a0 + ang), cy + rr * np.sin(a0 + ang)]))
        hp = np.concatenate(corners)  # counter-clockwise
        Vh, Fh = prism(hp, 0.0, th)
        # blade: straight spine at y = +w/2, convex edge rising to the tip
        xs = np.linspace(0, 1, 12)
        edge = np.column_stack([x0 + Lh + xs * Lb, -w / 2 + 0.85 * w * xs ** 3])
        bp = np.concatenate([edge, [[x0 + Lh + Lb * 0.98, w / 2 * 0.7], [x0 + Lh, w / 2]]])
        tb = q["blade_thickness"]
        zc = th / 2
        Vb, Fb = prism(bp, zc - tb / 2, zc + tb / 2)
        return concat([(Vb, Fb, 0), (Vh, Fh, 1)])

    def fit(self, P, support, fs, rng, support_tree=None) -> list[_Fit]:
        c, L, W, thick, u = _flat_pose(P, support)
        q = {k: v[0] for k, v in self.prior.items()}
        q.update(length=float(np.clip(L, 0.08, 0.45)), width=float(np.clip(W, 0.012, 0.06)),
                 thickness=float(np.clip(thick, 0.006, 0.035)))
        return flat_fits(q, c, u, support, L, self.prior["length"], self.truncation_sigma, fs, self.blade_top)

    def draw(self, q: dict, rng: np.random.Generator) -> dict:
        out = dict(q)
        m, s = self.prior["handle_frac"]
        out["handle_frac"] = float(m + s * np.clip(rng.standard_normal(), -2, 2))
        return out


class ScissorsModel:
    """Scissors: two elliptic finger loops (part "loop") + closed blades and shanks ("blade")."""

    part_names = ("blade", "loop")
    max_thickness = 0.014  #: thickest plausible closed scissors (m); bounds the support height estimate
    blade_top = 0.7        #: top of the blades / thickness (canonical z; see :func:`flat_fits`)
    prior = {
        "length": (0.20, 0.025), "width": (0.075, 0.01), "loop_frac": (0.36, 0.04),
        "thickness": (0.010, 0.002), "tube": (0.0045, 0.0005), "blade_width": (0.018, 0.003),
    }

    def __init__(self, truncation_sigma: float | None = 1.0) -> None:
        self.truncation_sigma = truncation_sigma   #: see :func:`flat_fits`

    def build(self, q: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        L, W, th = q["length"], q["width"], q["thickness"]
        r_t = min(q["tube"], th / 2)
        Ll = q["loop_frac"] * L
        x0 = -L / 2
        # two loops side by side, each an ellipse (centre line) inside its half of the width
        ax = Ll / 2 - r_t
        ay = W / 4 - r_t
        ang = np.linspace(0, 2 * np.pi, 28, endpoint=False)
        parts = []
        for sgn in (1.0, -1.0):
            cx, cy = x0 + Ll / 2, sgn * W / 4
            path = np.column_stack([cx + ax * np.cos(ang), cy + ay * np.sin(ang), np.full(len(ang), th / 2)])
            V, F = tube(path, a=r_t, b=th / 2, closed=True, plane_normal=[0, 0, 1])
            parts.append((V, F, 1))
        # shanks from each loop to the pivot, then the closed blade pair to the tip
        piv = x0 + Ll + 0.25 * (L - Ll)
        bw = q["blade_width"]
        shank = np.array([[x0 + Ll - r_t, -W / 4 - 0.004], [piv, -bw / 2], [piv, bw / 2],
                          [x0 + Ll - r_t, W / 4 + 0.004]])
        Vs, Fs = prism(shank, th * 0.2, th * 0.8)
        parts.append((Vs, Fs, 0))
        tip = x0 + L
        blade = np.array([[piv, -bw / 2], [tip, -0.001], [tip, 0.001], [piv, bw / 2]])  # CCW, convex
        Vb, Fb = prism(blade, th * 0.3, th * 0.7)
        parts.append((Vb, Fb, 0))
        return concat(parts)

    def fit(self, P, support, fs, rng, support_tree=None) -> list[_Fit]:
        c, L, W, thick, u = _flat_pose(P, support)
        q = {k: v[0] for k, v in self.prior.items()}
        q.update(length=float(np.clip(L, 0.08, 0.35)), width=float(np.clip(W, 0.03, 0.12)),
                 thickness=float(np.clip(thick, 0.004, 0.025)))
        return flat_fits(q, c, u, support, L, self.prior["length"], self.truncation_sigma, fs, self.blade_top)

    def draw(self, q: dict, rng: np.random.Generator) -> dict:
        out = dict(q)
        m, s = self.prior["loop_frac"]
        out["loop_frac"] = float(m + s * np.clip(rng.standard_normal(), -2, 2))
        return out

"""Pure-PyTorch point-cloud ops for the Contact-GraspNet extra (``atap[cgn]``).

``cgn-pytorch`` builds its PointNet++ on ``torch_geometric.nn.fps`` / ``radius`` / ``knn``
(through ``knn_interpolate``), which need the compiled ``pyg-lib`` or ``torch-cluster`` wheels.
Neither installs beside torch 2.13 here, so this module re-implements the three kernels with
the semantics of ``torch_cluster`` (same argument order, same output layout) in plain torch,
and :func:`patch_cgn_modules` rebinds the names inside the ``cgn_pytorch`` modules only:
``torch_geometric`` itself is never modified, so other users of pyg are not affected.

Semantics (``torch_cluster`` 1.6, which the weights were trained with):

* :func:`fps`: per batch example, ``ceil(ratio · n)`` indices; the first is example's first point
  (``random_start=False``) or a random one (drawn from ``generator``); each next one is the point
  farthest (squared Euclidean) from those chosen so far; ties go to the lowest index.
* :func:`radius`: for each query ``y[i]``, the points ``x[j]`` of the same example with
  ``|x[j] - y[i]|² < r²``, at most ``max_num_neighbors`` of them, **the first ones in index order**
  (as torch_cluster's kernels do — not the nearest). Callers that want a uniform subset of a dense
  ball shuffle the cloud first (:mod:`atap.grasping.contact_graspnet` does, with the episode rng).
* :func:`knn`: for each query ``y[i]`` its ``k`` nearest ``x[j]`` of the same example (fewer when
  the example has fewer points), nearest first.

Both neighbourhood ops return a ``(2, E)`` long tensor ``[row = y index, col = x index]`` sorted by
row, like ``torch_cluster``. Work is chunked so that at most ``chunk_elements`` distances are held
at once. Everything here runs on whatever device the inputs are on.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from atap.errors import ConfigError

try:  # torch is an optional dependency of atap: this module is only imported by the cgn extra.
    import torch
    from torch import Tensor
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("atap.grasping.torch_ops needs PyTorch, part of the Contact-GraspNet extra; install it with "
                      "`pip install torch==2.13.0` (see docs/learned_backends.md)") from exc

#: Largest (queries x points) distance block evaluated at once by radius / knn.
CHUNK_ELEMENTS = 8_000_000


def _batch_or_zeros(batch: Tensor | None, n: int, device) -> Tensor:
    if batch is None:
        return torch.zeros(n, dtype=torch.long, device=device)
    b = batch.to(torch.long).reshape(-1)
    if b.numel() != n:
        raise ValueError(f"batch vector has {b.numel()} entries for {n} points")
    return b


def _sq_dist(a: Tensor, b: Tensor) -> Tensor:
    """(A, B) squared distances between rows of a (A, D) and b (B, D) (matmul form, clamped at 0).

    Callers centre both sets on a common origin first so float32 keeps ~1e-7 m² accuracy.
    """
    return torch.clamp((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, min=0.0)


def fps(x: Tensor, batch: Tensor | None = None, ratio: float = 0.5, random_start: bool = False,
        batch_size: int | None = None, *, generator: torch.Generator | None = None) -> Tensor:
    """Farthest point sampling: indices (S,) into x (N, D), per example of ``batch`` (N,).

    ``ceil(ratio · n_b)`` samples per example b (``0 < ratio <= 1``). ``random_start=False`` starts
    at each example's first point (deterministic); otherwise at a point drawn from ``generator``.
    ``batch_size`` is accepted for signature compatibility and ignored.
    """
    if not (0.0 < float(ratio) <= 1.0):
        raise ValueError(f"fps ratio must lie in (0, 1], got {ratio}")
    x = x.reshape(x.shape[0], -1)
    n = x.shape[0]
    b = _batch_or_zeros(batch, n, x.device)
    out = []
    for ex in torch.unique(b, sorted=True):
        idx = torch.nonzero(b == ex, as_tuple=False).reshape(-1)
        p = x[idx].to(torch.float64 if x.dtype == torch.float64 else torch.float32)
        m = idx.numel()
        k = min(m, int(math.ceil(float(ratio) * m)))
        start = 0
        if random_start:
            start = int(torch.randint(m, (1,), generator=generator).item())
        sel = torch.empty(k, dtype=torch.long, device=x.device)
        sel[0] = start
        dmin = ((p - p[start]) ** 2).sum(1)
        for i in range(1, k):
            j = torch.argmax(dmin)
            sel[i] = j
            dmin = torch.minimum(dmin, ((p - p[j]) ** 2).sum(1))
        out.append(idx[sel])
    return torch.cat(out) if out else torch.zeros(0, dtype=torch.long, device=x.device)


def radius(x: Tensor, y: Tensor, r: float, batch_x: Tensor | None = None, batch_y: Tensor | None = None,
           max_num_neighbors: int = 32, num_workers: int = 1, batch_size: int | None = None) -> Tensor:
    """Radius neighbours: (2, E) ``[y index, x index]`` with |x - y|² < r², ≤ max_num_neighbors per y.

    x (N, D), y (M, D); the first neighbours in x's index order are kept (torch_cluster semantics).
    x is scanned in column blocks and a query stops once it has its neighbours, so a dense ball costs
    about one block and a sparse one a scan of all blocks with few hits.
    """
    x = x.reshape(x.shape[0], -1)
    y = y.reshape(y.shape[0], -1)
    bx = _batch_or_zeros(batch_x, x.shape[0], x.device)
    by = _batch_or_zeros(batch_y, y.shape[0], y.device)
    n, m = x.shape[0], y.shape[0]
    k = int(max_num_neighbors)
    if n == 0 or m == 0 or k <= 0:
        return torch.zeros((2, 0), dtype=torch.long, device=x.device)
    c = x.mean(0, keepdim=True)
    x, y = x - c, y - c
    r2 = float(r) ** 2
    xx = (x * x).sum(1)
    yy = (y * y).sum(1)
    one_example = bool((bx == bx[0]).all() and (by == bx[0]).all())
    count = torch.zeros(m, dtype=torch.long, device=x.device)
    rows, cols = [], []
    block = max(256, min(n, CHUNK_ELEMENTS // max(m, 1)))
    for c0 in range(0, n, block):
        open_rows = torch.nonzero(count < k, as_tuple=True)[0]
        if open_rows.numel() == 0:
            break
        xb = x[c0:c0 + block]
        # |y - x|² < r²  <=>  |x|² - 2 y·x < r² - |y|²
        d = torch.addmm(xx[c0:c0 + block][None, :], y[open_rows], xb.T, alpha=-2.0)
        hit = d < (r2 - yy[open_rows])[:, None]
        if not one_example:
            hit &= by[open_rows][:, None] == bx[c0:c0 + block][None, :]
        rr, cc = torch.nonzero(hit, as_tuple=True)                      # row-major: sorted by (row, col)
        if rr.numel() == 0:
            continue
        per_row = torch.bincount(rr, minlength=open_rows.numel())
        start = torch.cumsum(per_row, 0) - per_row
        rank = torch.arange(rr.numel(), device=x.device) - start[rr] + count[open_rows][rr]
        keep = rank < k
        g_rows = open_rows[rr[keep]]
        rows.append(g_rows)
        cols.append(cc[keep] + c0)
        count.index_add_(0, g_rows, torch.ones_like(g_rows))
    if not rows:
        return torch.zeros((2, 0), dtype=torch.long, device=x.device)
    row, col = torch.cat(rows), torch.cat(cols)
    order = torch.argsort(row * n + col)
    return torch.stack([row[order], col[order]], dim=0)


def knn(x: Tensor, y: Tensor, k: int, batch_x: Tensor | None = None, batch_y: Tensor | None = None,
        cosine: bool = False, num_workers: int = 1, batch_size: int | None = None) -> Tensor:
    """k nearest neighbours: (2, E) ``[y index, x index]``, for each y its k nearest x (nearest first)."""
    if cosine:
        raise ConfigError("atap.grasping.torch_ops.knn supports the Euclidean metric only; call it with cosine=False")
    x = x.reshape(x.shape[0], -1)
    y = y.reshape(y.shape[0], -1)
    bx = _batch_or_zeros(batch_x, x.shape[0], x.device)
    by = _batch_or_zeros(batch_y, y.shape[0], y.device)
    c = x.mean(0, keepdim=True) if x.shape[0] else 0.0
    x, y = x - c, y - c
    kk = min(int(k), x.shape[0])
    rows, cols = [], []
    if kk <= 0 or y.shape[0] == 0:
        return torch.zeros((2, 0), dtype=torch.long, device=x.device)
    step = max(1, CHUNK_ELEMENTS // max(x.shape[0], 1))
    for s in range(0, y.shape[0], step):
        yy, bb = y[s:s + step], by[s:s + step]
        d = _sq_dist(yy, x)
        d = torch.where(bb[:, None] == bx[None, :], d, torch.full_like(d, float("inf")))
        dist, idx = torch.topk(d, kk, dim=1, largest=False, sorted=True)
        ok = torch.isfinite(dist)
        rr = torch.arange(yy.shape[0], device=x.device)[:, None].expand_as(idx)
        rows.append(rr[ok] + s)
        cols.append(idx[ok])
    return torch.stack([torch.cat(rows), torch.cat(cols)], dim=0)


def knn_interpolate(x: Tensor, pos_x: Tensor, pos_y: Tensor, batch_x: Tensor | None = None,
                    batch_y: Tensor | None = None, k: int = 3, num_workers: int = 1) -> Tensor:
    """PointNet++ feature propagation: f(y) = Σ w_i f(x_i) / Σ w_i over the k nearest x_i, w_i = 1/d_i².

    x (N, F) features at pos_x (N, D); returns (M, F) at pos_y (M, D). Same as
    ``torch_geometric.nn.knn_interpolate`` (weights clamped at d² ≥ 1e-16).
    """
    with torch.no_grad():
        y_idx, x_idx = knn(pos_x, pos_y, k, batch_x=batch_x, batch_y=batch_y)
        diff = pos_x[x_idx] - pos_y[y_idx]
        w = 1.0 / torch.clamp((diff * diff).sum(dim=-1, keepdim=True), min=1e-16)
    num = torch.zeros((pos_y.shape[0], x.shape[1]), dtype=x.dtype, device=x.device).index_add_(0, y_idx, x[x_idx] * w)
    den = torch.zeros((pos_y.shape[0], 1), dtype=w.dtype, device=x.device).index_add_(0, y_idx, w)
    return num / den


#: (module, attribute) -> replacement, rebound by :func:`patch_cgn_modules`.
_CGN_BINDINGS: tuple[tuple[str, str, Any], ...] = (
    ("cgn_pytorch.pointnet2", "fps", fps),
    ("cgn_pytorch.pointnet2", "radius", radius),
    ("cgn_pytorch.pointnet2", "knn_interpolate", knn_interpolate),
    ("cgn_pytorch.util.pointnet2.models", "fps", fps),
    ("cgn_pytorch.util.pointnet2.models", "radius", radius),
    ("cgn_pytorch.util.pointnet2.models", "knn_interpolate", knn_interpolate),
    ("cgn_pytorch.inference", "farthest_point_sample", fps),
)


def patch_cgn_modules() -> list[str]:
    """Rebind fps / radius / knn_interpolate inside the imported ``cgn_pytorch`` modules to this module's
    pure-torch versions. Idempotent; returns the ``module.name`` bindings that were set.

    Only names in ``cgn_pytorch``'s own module namespaces change (they were bound by
    ``from torch_geometric.nn import fps, radius, knn_interpolate`` at import time).
    """
    done = []
    for mod_name, attr, fn in _CGN_BINDINGS:
        mod = sys.modules.get(mod_name)
        if mod is not None and hasattr(mod, attr):
            setattr(mod, attr, fn)
            done.append(f"{mod_name}.{attr}")
    return done

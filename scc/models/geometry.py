"""Geometry helpers shared by sensing and positioning: Jacobians of range equations and the
minimum-HDOP anchor subset (Sec. V: "the subset ... with the minimum HDOP")."""
from __future__ import annotations

from itertools import combinations

import numpy as np


def range_jacobian(point: np.ndarray, point_h: float, anchors: np.ndarray,
                   anchor_h: float) -> np.ndarray:
    """Rows (point - anchor)^T / ||point^3D - anchor^3D|| (eq. 6 for UAV_B, eq. 20 for UEs)."""
    diff = point[None, :] - anchors
    dist = np.sqrt((diff**2).sum(axis=1) + (point_h - anchor_h) ** 2)
    return diff / dist[:, None]


def hdop(jac: np.ndarray) -> float:
    """sqrt(tr((H^T H)^-1)); inf for a singular geometry."""
    g = jac.T @ jac
    if abs(np.linalg.det(g)) < 1e-12:
        return float("inf")
    return float(np.sqrt(np.trace(np.linalg.inv(g))))


class GeometryError(ValueError):
    """A scenario's geometry gives no usable anchor subset somewhere (degenerate geometry)."""


def _subsets(n: int, size: int) -> np.ndarray:
    """Every subset of ``size`` out of ``n``, in itertools.combinations order, as rows."""
    return np.array(list(combinations(range(n), size)), dtype=np.int64).reshape(-1, size)


def min_hdop_subset(point: np.ndarray, point_h: float, anchors: np.ndarray, anchor_h: float,
                    size: int, candidates: int = 12) -> tuple[int, ...]:
    """Indices of the `size` anchors with minimum HDOP at `point` (ties: lowest indices).

    Only the `candidates` nearest anchors are searched (all of them in the paper's scenario),
    which keeps large fleets tractable: C(200, 3) subsets would be 1.3 million. The HDOP of
    every subset is computed at once (the same sqrt(tr((H^T H)^-1)) as :func:`hdop`); the
    choice scans them in combinations order and keeps a later subset only if it is better by
    more than 1e-12.
    """
    near = np.sort(np.argsort(np.linalg.norm(anchors - point, axis=1), kind="stable")[:candidates])
    subs = _subsets(len(near), size)
    if not len(subs):
        raise GeometryError(f"fewer than {size} anchors near {point}")
    jac = range_jacobian(point, point_h, anchors[near], anchor_h)[subs]      # (S, size, 2)
    g = np.einsum("sik,sil->skl", jac, jac)
    det = g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] * g[:, 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(np.abs(det) < 1e-12, np.inf, np.sqrt((g[:, 0, 0] + g[:, 1, 1]) / det))
    best, best_row = float("inf"), None
    for row, value in enumerate(h):
        if value < best - 1e-12:
            best, best_row = float(value), row
    if best_row is None:
        raise GeometryError(f"no anchor subset of size {size} has a usable geometry at {point}")
    return tuple(int(near[i]) for i in subs[best_row])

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


def min_hdop_subset(point: np.ndarray, point_h: float, anchors: np.ndarray, anchor_h: float,
                    size: int, candidates: int = 12) -> tuple[int, ...]:
    """Indices of the `size` anchors with minimum HDOP at `point` (ties: lowest indices).

    Only the `candidates` nearest anchors are searched (all of them in the paper's scenario),
    which keeps large fleets tractable: C(200, 3) subsets would be 1.3 million.
    """
    near = np.sort(np.argsort(np.linalg.norm(anchors - point, axis=1), kind="stable")[:candidates])
    best, best_idx = float("inf"), None
    for sub in combinations(range(len(near)), size):
        idx = tuple(int(near[i]) for i in sub)
        h = hdop(range_jacobian(point, point_h, anchors[list(idx)], anchor_h))
        if h < best - 1e-12:
            best, best_idx = h, idx
    if best_idx is None:
        raise ValueError(f"no anchor subset of size {size} has a usable geometry at {point}")
    return best_idx

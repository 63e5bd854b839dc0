"""State sensing of UAV_A (eq. 2-10): TWR ranges, ML position estimate, CRLB, R_eta."""
from __future__ import annotations

import numba
import numpy as np
from scipy.linalg import block_diag

from .geometry import range_jacobian


def crlb(hp: np.ndarray, beacons: np.ndarray, h_v: float, sigma_d2: float) -> np.ndarray:
    """CRLB(q_j) = sigma_d^2 (H_j^T H_j)^-1 with H_j evaluated at the HP (eq. 4, 6).

    UAV_B and UAV_A fly at the same altitude, so the rows are horizontal unit vectors.
    """
    h = range_jacobian(hp, h_v, beacons, h_v)
    return sigma_d2 * np.linalg.inv(h.T @ h)


def noise_cov(crlb_q: np.ndarray, sigma_v: float, sigma_a: float) -> np.ndarray:
    """R_eta,j = blkdiag(R_dq,j, R_v, R_a) (eq. 10), with R_dq,j = CRLB (eq. 7)."""
    return block_diag(crlb_q, sigma_v**2 * np.eye(2), sigma_a**2 * np.eye(2))


# Hot-path helpers are inlined into their callers (no call overhead, no array-view refcounts);
# error_model="numpy" gives IEEE results instead of Python's ZeroDivisionError checks.
_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def measure_ranges(q, beacons, sigma_d, z, out):
    """d^_i = ||q^3D - b_i^3D|| + n_d (eq. 2), same altitude; rounded to float32 (MAVLink float).

    q is the true horizontal position (an array or a 2-tuple).
    """
    for i in range(beacons.shape[0]):
        dx = q[0] - beacons[i, 0]
        dy = q[1] - beacons[i, 1]
        out[i] = np.float64(np.float32(np.sqrt(dx * dx + dy * dy) + sigma_d * z[i]))


@numba.njit(**_INLINE)
def measure_kinematics(x, sigma_v, sigma_a, z, out):
    """v^ = v + n_v, a^ = a + n_a (eq. 8), float32; out = [v^_x, v^_y, a^_x, a^_y]."""
    out[0] = np.float64(np.float32(x[2] + sigma_v * z[0]))
    out[1] = np.float64(np.float32(x[3] + sigma_v * z[1]))
    out[2] = np.float64(np.float32(x[4] + sigma_a * z[2]))
    out[3] = np.float64(np.float32(x[5] + sigma_a * z[3]))


@numba.njit(**_INLINE)
def _add_row(ne, hx, hy, res):
    """The normal equations (H^T H, H^T r) of a 2-D least-squares problem, as the tuple
    (g00, g01, g11, b0, b1), with one more row h = (hx, hy) and residual res added."""
    return (ne[0] + hx * hx, ne[1] + hx * hy, ne[2] + hy * hy, ne[3] + hx * res, ne[4] + hy * res)


@numba.njit(**_INLINE)
def _gauss_newton_step(ranges, points, idx, dz, px, py):
    """One Gauss-Newton step of eq. (21)-(23) at (px, py): solves (H^T H) s = H^T (r - d(p)).

    Returns (solvable, s_x, s_y); solvable is False (and s = 0) when H^T H is singular.
    """
    ne = (0.0, 0.0, 0.0, 0.0, 0.0)
    for i in range(idx.shape[0]):
        dx = px - points[idx[i], 0]
        dy = py - points[idx[i], 1]
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        ne = _add_row(ne, dx / d, dy / d, ranges[i] - d)
    g00, g01, g11, r0, r1 = ne
    det = g00 * g11 - g01 * g01
    solvable = det != 0.0
    sx = 0.0
    sy = 0.0
    if solvable:
        sx = (g11 * r0 - g01 * r1) / det
        sy = (g00 * r1 - g01 * r0) / det
    return solvable, sx, sy


@numba.njit(**_INLINE)
def _step_bound(tol):
    """The smallest v with sqrt(v) >= tol: since sqrt is correctly rounded and monotone,
    sqrt(v) < tol holds exactly when v < _step_bound(tol) (for every v >= 0, inf and nan), so
    the stopping test needs no square root."""
    if tol <= 0.0:
        return 0.0                  # sqrt(v) < tol never holds (nor does v < 0)
    v = tol * tol                   # within an ulp or two of the bound (nan stays nan)
    while v > 0.0 and np.sqrt(v) >= tol:
        v = np.nextafter(v, -np.inf)
    while not (np.sqrt(v) >= tol) and v < np.inf:
        v = np.nextafter(v, np.inf)
    return v


@numba.njit(**_INLINE)
def _ils_iteration(ranges, points, idx, dz, px, py, it, step_bound, max_iter):
    """One iteration of the ILS of eq. (19)-(23): returns (x, y, iterations, continue?).

    It stops (continue? = False) when the step is below `tol` metres (|s|^2 < step_bound =
    _step_bound(tol)), after `max_iter` steps, or when the normal equations are singular (the
    point is then left where it was).
    """
    it += 1
    solvable, sx, sy = _gauss_newton_step(ranges, points, idx, dz, px, py)
    going = False
    if solvable:
        px += sx
        py += sy
        going = not (sx * sx + sy * sy < step_bound) and it < max_iter
    return px, py, it, going


@numba.njit(**_INLINE)
def ils_solve(ranges, points, idx, dz, gx, gy, tol, max_iter):
    """Iterative least squares (eq. 19-23) for a 2-D point from ranges to 3-D anchors.

    Anchor i is at horizontal position points[idx[i]] and a height difference `dz` from the
    point (no anchor array is gathered). Starts at (gx, gy); see :func:`_ils_iteration` for
    when it stops. Returns (x, y, iterations used). Used for the ML estimate of UAV_A positions
    (Gaussian ranges: ML = nonlinear LS) and, through :func:`ils_solve_many`, for the UEs.
    """
    px = gx
    py = gy
    it = 0
    step_bound = _step_bound(tol)
    going = it < max_iter
    while going:                # one exit, so numba can drop the array reference counting
        px, py, it, going = _ils_iteration(ranges, points, idx, dz, px, py, it, step_bound,
                                           max_iter)
    return px, py, it


@numba.njit(**_INLINE)
def linear_start(ranges, points, idx, gx, gy):
    """A closed-form start for the ILS of eq. (19)-(23): the ranges squared and differenced
    against the first anchor's, ||p - a_i||^2 - ||p - a_0||^2 = r_i^2 - r_0^2 (the common height
    difference cancels), are linear in p; their least-squares solution (exact for three anchors
    and exact ranges). Returns (gx, gy) when the anchors are collinear (the system is singular)
    or the solution is not finite."""
    x0 = points[idx[0], 0]
    y0 = points[idx[0], 1]
    r0 = ranges[0] * ranges[0]
    ne = (0.0, 0.0, 0.0, 0.0, 0.0)
    for i in range(1, idx.shape[0]):
        xi = points[idx[i], 0]
        yi = points[idx[i], 1]
        rhs = r0 - ranges[i] * ranges[i] + (xi * xi - x0 * x0) + (yi * yi - y0 * y0)
        ne = _add_row(ne, 2.0 * (xi - x0), 2.0 * (yi - y0), rhs)
    g00, g01, g11, b0, b1 = ne
    det = g00 * g11 - g01 * g01
    px = gx
    py = gy
    if det > 1e-12 * (g00 * g11 + 1e-300):
        sx = (g11 * b0 - g01 * b1) / det
        sy = (g00 * b1 - g01 * b0) / det
        if np.isfinite(sx) and np.isfinite(sy):
            px = sx
            py = sy
    return px, py


@numba.njit(**_INLINE)
def ils_solve_many(ranges, points, idx, dz, guess, tol, max_iter, fix, iterations, going):
    """:func:`ils_solve` for the n points of rows ranges[m], idx[m] at once, each started at
    :func:`linear_start` (guess[m] where that has no solution).

    Every point does exactly the iterations ils_solve would do from that start; they are only
    interleaved (one iteration of every unfinished point per round), so the long dependency
    chains of different points (square roots, divisions) overlap. Writes fix (n, 2) and
    iterations (n,); `going` (n,) is work space.
    """
    n = ranges.shape[0]
    step_bound = _step_bound(tol)
    active = 0
    for m in range(n):
        fix[m, 0], fix[m, 1] = linear_start(ranges[m], points, idx[m], guess[m, 0], guess[m, 1])
        iterations[m] = 0
        going[m] = 0 < max_iter
        active += going[m]
    while active > 0:
        active = 0
        for m in range(n):
            if going[m]:
                fix[m, 0], fix[m, 1], iterations[m], going[m] = _ils_iteration(
                    ranges[m], points, idx[m], dz, fix[m, 0], fix[m, 1], iterations[m],
                    step_bound, max_iter)
                active += going[m]


@numba.njit(cache=True, error_model="numpy")
def ils_fix(ranges, anchors, dz, guess, tol, max_iter, out):
    """:func:`ils_solve` with anchors given as rows of `anchors`; writes the fix to `out` and
    returns the number of iterations used."""
    px, py, it = ils_solve(ranges, anchors, np.arange(anchors.shape[0]), dz, guess[0], guess[1],
                           tol, max_iter)
    out[0] = px
    out[1] = py
    return it


@numba.njit(**_INLINE)
def estimate_state_at(ranges, kin, beacons, triple, hp, tol, max_iter, out):
    """x^_j = [dq^, v^, a^] (eq. 7, 9): ML position from the ranges to beacons[triple], minus
    the HP (the ML iteration starts at the HP)."""
    qx, qy, _ = ils_solve(ranges, beacons, triple, 0.0, hp[0], hp[1], tol, max_iter)
    out[0] = qx - hp[0]
    out[1] = qy - hp[1]
    out[2] = kin[0]
    out[3] = kin[1]
    out[4] = kin[2]
    out[5] = kin[3]


@numba.njit(cache=True, error_model="numpy")
def estimate_state(ranges, kin, beacons, hp, tol, max_iter, out):
    """x^_j = [dq^, v^, a^] (eq. 7, 9) with the UAV_A's three beacons given as rows of `beacons`."""
    estimate_state_at(ranges, kin, beacons, np.arange(beacons.shape[0]), hp, tol, max_iter, out)

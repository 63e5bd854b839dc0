"""UAV_A dynamics (eq. 11, 56-68) and the LQR gain.

State ordering (eq. 1): x = [dq_x, dq_y, v_x, v_y, a_x, a_y]. The continuous model (eq. 56-58,
with the y-axis of eq. 58 written in y, MODEL_NOTES pitfall 2) is discretised by an exact
zero-order hold with python-control; the closed form it must equal is :func:`zoh_position_gain`
etc. (eq. 59-61 with the factor 1/2 of MODEL_NOTES pitfall 1).

The simulated vehicles' inner loops step the same model at other step lengths with
:func:`zoh_discretisation`, the ZOH in closed form (no python-control, microseconds per step
length), so that nothing slow runs inside a vehicle's loop.

python-control imports matplotlib, which the SIL processes must not load, so it is imported only
inside :func:`discretise` and :func:`lqr_gain`, and :meth:`Plant.build` keeps A, B and K on disk
(:func:`plant_cache_path`, next to numba's cache, filled by ``python -m scc.warmup``): on a warm
machine no process calls python-control at all.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from scc import atomic


def continuous_model(rho: float) -> tuple[np.ndarray, np.ndarray]:
    """A_c, B_c of eq. (56)-(58): triple integrator per axis with first-order acceleration lag."""
    a = np.zeros((6, 6))
    a[0, 2] = a[1, 3] = 1.0          # dq' = v        (56)
    a[2, 4] = a[3, 5] = 1.0          # v'  = a        (57)
    a[4, 4] = a[5, 5] = -1.0 / rho   # a'  = (u - a)/rho  (58)
    b = np.zeros((6, 2))
    b[4, 0] = b[5, 1] = 1.0 / rho
    return a, b


def discretise(rho: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A_j, B_j of eq. (11) by exact ZOH discretisation (python-control ``c2d``)."""
    import control

    ac, bc = continuous_model(rho)
    sysd = control.c2d(control.ss(ac, bc, np.eye(6), np.zeros((6, 2))), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def zoh_discretisation(rho: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A_j, B_j of eq. (11): the exact ZOH of eq. (56)-(58) in closed form.

    Per axis (position p, velocity v, acceleration a; e = exp(-dt/rho)), integrating
    x' = A_c x + B_c u over one step with u held:

        a_{t+1} = e a_t + (1 - e) u
        v_{t+1} = v_t + rho (1 - e) a_t + (dt - rho (1 - e)) u
        p_{t+1} = p_t + dt v_t + (rho dt - rho^2 (1 - e)) a_t
                  + (dt^2/2 - rho dt + rho^2 (1 - e)) u

    i.e. A of eq. (62)-(64) and B of eq. (59)-(61) with the factor 1/2 of dt^2 (MODEL_NOTES
    pitfall 1). Equals :func:`discretise` (python-control ``c2d``) to rounding (~1e-15
    relative); ``-expm1`` keeps 1 - e accurate for dt << rho.
    """
    one_minus_e = -np.expm1(-dt / rho)
    e = 1.0 - one_minus_e
    a = np.eye(6)
    b = np.zeros((6, 2))
    for axis in (0, 1):
        p, v, acc = axis, axis + 2, axis + 4
        a[p, v] = dt
        a[p, acc] = rho * dt - rho**2 * one_minus_e
        a[v, acc] = rho * one_minus_e
        a[acc, acc] = e
        b[p, axis] = dt**2 / 2 - rho * dt + rho**2 * one_minus_e
        b[v, axis] = dt - rho * one_minus_e
        b[acc, axis] = one_minus_e
    return a, b


def printed_discretisation(rho: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A_j, B_j exactly as eq. (59)-(65) print them (state order of eq. 1, y-axis as x).

    A (eq. 62-64) equals the exact ZOH; B's position entry, rho^2 (1 - e^(-dt/rho)) +
    dt (dt - rho) (eq. 59, 65), lacks the factor 1/2 of dt^2 (MODEL_NOTES pitfall 1), so it
    is dt^2/2 larger than the exact one. The paper's own figures were most likely simulated
    with it (``dynamics.discretisation: paper``).
    """
    e = np.exp(-dt / rho)
    a = np.eye(6)
    b = np.zeros((6, 2))
    for axis in (0, 1):
        p, v, acc = axis, axis + 2, axis + 4
        a[p, v] = dt                                          # eq. (63)
        a[p, acc] = rho**2 * e + rho * dt - rho**2            # eq. (64)
        a[v, acc] = rho * (1 - e)
        a[acc, acc] = e
        b[p, axis] = rho**2 * (-e + 1) + dt * (-rho + dt)     # eq. (65), as printed
        b[v, axis] = dt + rho * (e - 1)
        b[acc, axis] = 1 - e
    return a, b


def zoh_position_gain(rho: float, dt: float) -> float:
    """Position response to a unit commanded acceleration held over one slot (corrected eq. 59/65)."""
    return dt**2 / 2 - rho * dt + rho**2 * (1 - np.exp(-dt / rho))


def process_noise_cov(dt: float, sx2: float, sy2: float) -> np.ndarray:
    """Q_w of eq. (66)-(68), in the state ordering of eq. (1)."""
    q = np.zeros((6, 6))
    for axis, s2 in ((0, sx2), (1, sy2)):
        p, v, a = axis, axis + 2, axis + 4
        q[p, p] = dt**3 * s2 / 3
        q[p, v] = q[v, p] = dt**2 * s2 / 2
        q[v, v] = dt * s2
        q[a, a] = s2
    return q


def lqr_gain(a: np.ndarray, b: np.ndarray, q_weights, r_weights) -> np.ndarray:
    """K_j in the paper's convention u = K x (MODEL_NOTES pitfall 4: dlqr returns u = -K x)."""
    import control

    k, _, _ = control.dlqr(a, b, np.diag(q_weights), np.diag(r_weights))
    return -np.asarray(k)


@dataclass(frozen=True)
class Plant:
    """Discrete model of one UAV_A: A, B, K, A^(c) = A + BK (eq. 27), Q_w and its Cholesky factor."""

    a: np.ndarray
    b: np.ndarray
    k: np.ndarray
    a_cl: np.ndarray
    q_w: np.ndarray
    q_w_chol: np.ndarray
    accel_limit: float

    @classmethod
    def build(cls, rho: float, dt: float, sx2: float, sy2: float, q_weights, r_weights,
              accel_limit: float, discretisation: str = "exact") -> "Plant":
        """The plant by exact ZOH (``discretisation="exact"``) or with eq. (59)-(65) as printed
        (``"paper"``); the LQR gain is computed for the same A, B, so the CC and the vehicle
        agree on the model."""
        if discretisation not in DISCRETISATIONS:
            raise ValueError(f"unknown discretisation {discretisation!r}")
        a, b, k = discretised_plant(rho, dt, q_weights, r_weights, discretisation)
        q_w = process_noise_cov(dt, sx2, sy2)
        chol = np.linalg.cholesky(q_w) if np.all(np.diag(q_w) > 0) else np.zeros((6, 6))
        return cls(a, b, k, a + b @ k, q_w, chol, float(accel_limit))


DISCRETISATIONS = {"exact": discretise, "paper": printed_discretisation}


def plant_cache_path(rho: float, dt: float, q_weights, r_weights, discretisation: str) -> Path:
    """Where :func:`discretised_plant` keeps A, B, K for these inputs: a file named by a hash of
    the inputs, of this module's source and of the python-control version, in the directory of
    numba's cache (``NUMBA_CACHE_DIR``, set by :mod:`scc`)."""
    key = json.dumps([float(rho), float(dt), [float(q) for q in q_weights],
                      [float(r) for r in r_weights], discretisation,
                      importlib.metadata.version("control")])
    digest = hashlib.sha256(key.encode() + Path(__file__).read_bytes()).hexdigest()[:24]
    root = Path(os.environ.get("NUMBA_CACHE_DIR") or Path(__file__).parent / "__pycache__")
    return root / "plants" / f"plant-{digest}.npz"


def discretised_plant(rho: float, dt: float, q_weights, r_weights,
                      discretisation: str = "exact") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B (eq. 11 by `discretisation`) and the LQR gain K for them, from the disk cache when
    present, else computed with python-control and stored (atomically; a cache that cannot be
    written is skipped)."""
    path = plant_cache_path(rho, dt, q_weights, r_weights, discretisation)
    try:
        with np.load(path) as f:
            return f["a"].copy(), f["b"].copy(), f["k"].copy()
    except (OSError, KeyError, ValueError):
        pass
    a, b = DISCRETISATIONS[discretisation](rho, dt)
    k = lqr_gain(a, b, q_weights, r_weights)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic.replace_file(path, lambda out: np.savez(out, a=a, b=b, k=k))
    except OSError:
        pass
    return a, b, k


@numba.njit(cache=True, inline="always", error_model="numpy")
def step_truth(a, b, l_w, x, u, z, out):
    """x_{t+1} = A x_t + B u_t + w_t with w_t = L_w z (eq. 11); u may be zero (no control)."""
    for r in range(6):
        s = 0.0
        for c in range(6):
            s += a[r, c] * x[c]
        s += b[r, 0] * u[0] + b[r, 1] * u[1]
        w = 0.0
        for c in range(r + 1):
            w += l_w[r, c] * z[c]
        out[r] = s + w


@numba.njit(cache=True, inline="always", error_model="numpy")
def command(k, x, limit, out):
    """u = K x (eq. 12-14), clipped to the vehicle limit and rounded to float32 (MAVLink float)."""
    for r in range(2):
        s = 0.0
        for c in range(6):
            s += k[r, c] * x[c]
        if s > limit:
            s = limit
        elif s < -limit:
            s = -limit
        out[r] = np.float64(np.float32(s))

"""Finite-blocklength success probability and blocklength allocation (eq. 52, 70-72).

Q^-1 is taken from scipy once per scenario (the target success rate is fixed): ``ndtri`` from
scipy.special, the function scipy.stats.norm.isf is built on (scipy.stats itself takes a second
to import, in every SIL process); Q itself is evaluated in compiled code as 0.5 erfc(x / sqrt 2),
both checked against scipy.stats.norm in tests.
"""
from __future__ import annotations

import math

import numba
from scipy.special import ndtri

LN2 = math.log(2.0)


def q_inverse(p: float) -> float:
    """Q^-1(p), Q the Gaussian tail function: -ndtri(p), as scipy.stats.norm.isf(p)."""
    return float(-ndtri(p))


# Acklam's rational approximation of the standard normal quantile (relative error < 1.2e-9),
# refined by one Halley step on 0.5 erfc(-z / sqrt 2) to full double precision.
_A = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
      1.383577518672690e+02, -3.066479806614716e+01, 2.506628277459239e+00)
_B = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
      6.680131188771972e+01, -1.328068155288572e+01)
_C = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
      -2.549732539343734e+00, 4.374664141464968e+00, 2.938163982698783e+00)
_D = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
      3.754408661907416e+00)
_P_LOW = 0.02425


@numba.njit(cache=True, inline="always", error_model="numpy")
def _tail_poly(q):
    """Acklam's tail branch: Phi^-1(p) for p = exp(-q^2 / 2) small."""
    num = ((((_C[0] * q + _C[1]) * q + _C[2]) * q + _C[3]) * q + _C[4]) * q + _C[5]
    return num / ((((_D[0] * q + _D[1]) * q + _D[2]) * q + _D[3]) * q + 1.0)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _phi_inverse_lower(u):
    """Phi^-1(u) for 0 < u <= 0.5 (where it is <= 0 and the refinement is exact)."""
    if u < _P_LOW:
        z = _tail_poly(math.sqrt(-2.0 * math.log(u)))
    else:
        q = u - 0.5
        r = q * q
        num = (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * q
        z = num / (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + 1.0)
    e = 0.5 * math.erfc(-z / math.sqrt(2.0)) - u                       # Phi(z) - u
    w = e * math.sqrt(2.0 * math.pi) * math.exp(z * z / 2.0)
    return z - w / (1.0 + z * w / 2.0)


@numba.njit(cache=True, inline="always", error_model="numpy")
def q_inverse_compiled(p):
    """Q^-1(p) = Phi^-1(1 - p) in compiled code, 0 < p < 1 (for schemes whose per-link target
    changes per slot); tested against scipy.stats.norm.isf."""
    if p <= 0.5:
        return -_phi_inverse_lower(p)
    return _phi_inverse_lower(1.0 - p)


def per_link_target(success_rate: float, links: int = 3) -> float:
    """(P_req^(c))^(1/3): each of the three UAV_B links gets the same success rate (eq. 52)."""
    return success_rate ** (1.0 / links)


@numba.njit(cache=True, inline="always", error_model="numpy")
def q_function(x):
    """Q(x) = (2 pi)^-1/2 int_x^inf e^{-z^2/2} dz (below eq. 70)."""
    return 0.5 * math.erfc(x / math.sqrt(2.0))


@numba.njit(cache=True, inline="always", error_model="numpy")
def dispersion(gamma):
    """V = 1 - (1 + gamma)^-2 (below eq. 71)."""
    return 1.0 - 1.0 / ((1.0 + gamma) * (1.0 + gamma))


@numba.njit(cache=True, inline="always", error_model="numpy")
def success_probability(theta, gamma, data_bits):
    """P^(s)(theta, gamma) = 1 - Q(f(theta, gamma)) (eq. 70, 71)."""
    if theta <= 0.0:
        return 0.0
    v = dispersion(gamma)
    if v <= 0.0:
        return 0.0
    f = LN2 * math.sqrt(theta / v) * (math.log2(1.0 + gamma) - data_bits / theta)
    return 1.0 - q_function(f)


@numba.njit(cache=True, inline="always", error_model="numpy")
def blocklength(q_inv, gamma, data_bits):
    """theta(P, gamma) of eq. (72) for a target success rate P with q_inv = Q^-1(1 - P), P >= 0.5.

    Eq. (72) is 2D / {b + 2C - sqrt(b^2 + 4Cb)} with b = (V/D)(q_inv/ln 2)^2, C = log2(1+gamma);
    it is evaluated in the algebraically equal form D (b + 2C + sqrt(b^2 + 4Cb)) / (2 C^2), which
    has no cancellation in deep fades.
    """
    c = math.log2(1.0 + gamma)
    if c <= 0.0:
        return math.inf
    b = dispersion(gamma) / data_bits * (q_inv / LN2) ** 2
    return data_bits * (b + 2.0 * c + math.sqrt(b * b + 4.0 * c * b)) / (2.0 * c * c)


@numba.njit(cache=True, inline="always", error_model="numpy")
def allocate(q_inv, gamma, data_bits, cap, integer):
    """Symbols for one scheduled link (eq. 52) and whether the per-link cap bound.

    theta is eq. (72)'s real value, or rounded up to whole symbols when `integer`
    (``radio.integer_blocklength``). MODEL_NOTES pitfall 3: theta diverges in deep fades, so it
    is capped; when the cap binds the link sends with the cap and its success probability is
    what eq. (70) gives for it.
    """
    theta = blocklength(q_inv, gamma, data_bits)
    if theta > cap:
        return float(cap), True
    if integer:
        return float(math.ceil(theta)), False
    return theta, False

"""Finite-blocklength success probability and blocklength allocation (eq. 52, 70-72).

Q^-1 is taken from scipy.stats once per scenario (the target success rate is fixed); Q itself is
evaluated in compiled code as 0.5 erfc(x / sqrt 2), checked against scipy.stats.norm.sf in tests.
"""
from __future__ import annotations

import math

import numba
from scipy.stats import norm

LN2 = math.log(2.0)


def q_inverse(p: float) -> float:
    """Q^-1(p), Q the Gaussian tail function (scipy.stats.norm.isf)."""
    return float(norm.isf(p))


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

"""Eq. (52) solved exactly: the per-link success targets of one sensing that meet its overall
target with the fewest symbols.

Eq. (52) gives each of the three UAV_B links of a sensed UAV_A the same target P^(1/3). What the
sensing needs is only the product (eq. 37): P^(c) = P_1 P_2 P_3 >= P. So

    minimise  theta_1 + theta_2 + theta_3   subject to   sum_k log P^(s)_k(theta_k) >= log P,
              0 < theta_k <= cap,

with P^(s)_k(theta) = Phi(f_k(theta)) of eq. (70), f_k = ln 2 sqrt(theta / V_k) (C_k - D / theta)
(eq. 71, C_k = log2(1 + gamma_k), V_k = 1 - (1 + gamma_k)^-2). f_k is increasing and concave in
theta and log Phi is increasing and concave, so each log P^(s)_k is concave: a convex problem
whose optimum is the water-filling point where every link below the cap has the same marginal
success per symbol, d log P^(s)_k / d theta_k = nu, and a link at the cap has at least nu there.

The solver works in q_k = f_k(theta_k) = Q^-1(1 - P_k), the per-link target of eq. (72):
theta(q) = u^2 with u = (q / kappa + sqrt(q^2 / kappa^2 + 4 C D)) / (2 C), kappa = ln 2 / sqrt V,
which is eq. (72) written for sqrt(theta) (:func:`scc.models.blocklength.blocklength`), and the
log-marginal is F(q) = log phi(q) - log Phi(q) + log f'(theta(q)), strictly decreasing in q.
Newton's method on F_k(q_k) = s (all k) and sum_k log Phi(q_k) = log P, from the equal split;
its Jacobian is an arrowhead, solved in closed form. A link whose optimum lies above its cap is
fixed there (it contributes P^(s)(cap)) and the others share what is left; capping a link only
lowers the others' common marginal, so no capped link is ever released. When even three capped
links cannot reach P (a deep fade), no allocation under the cap can: the split is then the equal
one of eq. (52), whose capped links send with the cap as every scheme's do.
"""
from __future__ import annotations

import math

import numba

from .blocklength import q_inverse_compiled

_INLINE = dict(cache=True, inline="always", error_model="numpy")
_LOG_2PI_HALF = 0.5 * math.log(2.0 * math.pi)
NEWTON_STEPS = 40
"""Newton steps at most per solve (it converges in 3-6 from the equal split)."""
TOLERANCE = 1e-12
"""Newton stops when every step in q is below this (q is of order 1-5)."""


@numba.njit(**_INLINE)
def _log_phi_cdf(q):
    """(log Phi(q), phi(q) / Phi(q)) with Phi(q) = 1 - Q(q) (eq. 70), accurate for large q."""
    tail = 0.5 * math.erfc(q / math.sqrt(2.0))
    pdf = math.exp(-0.5 * q * q - _LOG_2PI_HALF)
    return math.log1p(-tail), pdf / (1.0 - tail)


@numba.njit(**_INLINE)
def q_at(theta, c, kappa, data_bits):
    """f(theta) of eq. (71): the q = Q^-1(1 - P^(s)) a link of capacity c sends at with theta."""
    r = math.sqrt(theta)
    return kappa * (c * r - data_bits / r)


@numba.njit(**_INLINE)
def _link_terms(q, c, kappa, data_bits):
    """(log Phi(q), phi / Phi, F(q), dF/dq) of one link: F is the log of the marginal success
    d log P^(s) / d theta at the theta of eq. (72) for q (see the module docstring)."""
    s = math.sqrt(q * q / (kappa * kappa) + 4.0 * c * data_bits)
    u = (q / kappa + s) / (2.0 * c)                   # sqrt(theta(q)), eq. (72)
    log_cdf, w = _log_phi_cdf(q)
    cu2 = c * u * u
    # f'(theta) = kappa (C u^2 + D) / (2 u^3); du/dq = u / (kappa s)
    f = -0.5 * q * q - _LOG_2PI_HALF - log_cdf + math.log(kappa * (cu2 + data_bits) / 2.0) \
        - 3.0 * math.log(u)
    df = -q - w - (cu2 + 3.0 * data_bits) / (u * (cu2 + data_bits)) * (u / (kappa * s))
    return log_cdf, w, f, df


@numba.njit(**_INLINE)
def _equal_q(log_target, links):
    """Q^-1(1 - P^(1/links)) for the overall target exp(log_target): the equal split."""
    return q_inverse_compiled(-math.expm1(log_target / links))


@numba.njit(**_INLINE)
def _put(t, k, v):
    """The 3-tuple t with element k replaced by v (the solver's vectors are tuples: no
    allocation)."""
    return (v if k == 0 else t[0], v if k == 1 else t[1], v if k == 2 else t[2])


@numba.njit(**_INLINE)
def _solve_free(log_target, free, q, c, kappa, data_bits):
    """The water-filling q of the links with free[k] (their log Phi summing to log_target);
    the others keep q[k]."""
    n = free[0] + free[1] + free[2]
    if n == 0:
        return q
    q0 = _equal_q(log_target, n)
    a = q
    for k in range(3):
        if free[k]:
            a = _put(a, k, q0)
    if n == 1:
        return a
    lo = q_inverse_compiled(-math.expm1(log_target))   # q of one link carrying all of P
    s = 0.0
    for k in range(3):
        if free[k]:
            s += _link_terms(a[k], c[k], kappa[k], data_bits)[2] / n
    for _ in range(NEWTON_STEPS):
        r_g, num, den = -log_target, 0.0, 0.0
        r, d = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
        for k in range(3):
            if free[k]:
                lc, w, f, df = _link_terms(a[k], c[k], kappa[k], data_bits)
                r_g += lc
                num += w * (f - s) / df
                den += w / df
                r, d = _put(r, k, f - s), _put(d, k, df)
        ds = (num - r_g) / den                          # the arrowhead's closed-form solve
        step = 0.0
        for k in range(3):
            if free[k]:
                qk = max(a[k] + (ds - r[k]) / d[k], 0.5 * (a[k] + lo))   # stay above lo
                step = max(step, abs(qk - a[k]))
                a = _put(a, k, qk)
        s += ds
        if step < TOLERANCE:
            break
    return a


@numba.njit(**_INLINE)
def _capacity_terms(gamma):
    """(C, kappa) of a link at SNR gamma: C = log2(1 + gamma), kappa = ln 2 / sqrt(V)."""
    c = math.log2(1.0 + gamma)
    v = 1.0 - 1.0 / ((1.0 + gamma) * (1.0 + gamma))
    if c <= 0.0 or v <= 0.0:
        return 0.0, 0.0
    return c, math.log(2.0) / math.sqrt(v)


@numba.njit(cache=True, error_model="numpy")
def split_targets(p, gamma0, gamma1, gamma2, data_bits, cap):
    """The per-link targets (q_1, q_2, q_3), q_k = Q^-1(1 - P_k) (eq. 72's argument), of the
    fewest-symbol split of the overall target p over three links at SNRs gamma_k with the
    blocklength cap, and whether the split met p. A link at the cap gets q = inf (allocate then
    sends with the cap and eq. 70 gives its P^(s)); when no allocation under the cap reaches p,
    the equal split of eq. (52) and False."""
    log_target = math.log(p)
    c0, k0 = _capacity_terms(gamma0)
    c1, k1 = _capacity_terms(gamma1)
    c2, k2 = _capacity_terms(gamma2)
    equal = _equal_q(log_target, 3)
    if c0 == 0.0 or c1 == 0.0 or c2 == 0.0:
        return equal, equal, equal, False
    c, kappa = (c0, c1, c2), (k0, k1, k2)
    qcap = (q_at(cap, c0, k0, data_bits), q_at(cap, c1, k1, data_bits),
            q_at(cap, c2, k2, data_bits))
    reach = 0.0
    for k in range(3):
        if qcap[k] <= 0.0:                              # below 1/2 at the cap: never enough
            return equal, equal, equal, False
        reach += _log_phi_cdf(qcap[k])[0]
    if reach < log_target:
        return equal, equal, equal, False
    free, q, rest = (1, 1, 1), (equal, equal, equal), log_target
    for _ in range(3):                                  # each round caps at least one more link
        q = _solve_free(rest, free, q, c, kappa, data_bits)
        capped = False
        for k in range(3):
            if free[k] and q[k] > qcap[k]:
                rest -= _log_phi_cdf(qcap[k])[0]
                free, q, capped = _put(free, k, 0), _put(q, k, math.inf), True
        if not capped:
            break
    return q[0], q[1], q[2], True

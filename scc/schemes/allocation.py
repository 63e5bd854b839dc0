"""Blocklength allocation helpers shared by the schemes (eq. 37, 52, 70-72): the equal split of
eq. (52) and its exact solution (:mod:`scc.models.link_split`).

Numba reference-counts every array a helper takes, and it can prune those counts only in simple
code, so the helpers that run inside a scheme's loops take and return scalars; the loops write
the plan's arrays themselves. A scheme's ``plan`` takes the arrays it needs out of the records
once, at its top.
"""
from __future__ import annotations

import numba

from ..models.blocklength import allocate, success_probability
from ..models.link_split import split_targets

_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def link_allocation(q_inv, gamma, radio):
    """(theta, cap hit, P^(s)) of one link at SNR gamma for the per-link target given by
    q_inv = Q^-1(1 - P): eq. (72), capped (see :func:`scc.models.blocklength.allocate`), and eq. (70)
    for what was allocated. `radio` is :class:`~scc.records.RadioModel`."""
    th, hit = allocate(q_inv, gamma, radio.data_bits, radio.cap, radio.integer)
    return th, hit, success_probability(th, gamma, radio.data_bits)


@numba.njit(**_INLINE)
def schedule_all(pl, on, q_inv):
    """phi_j = on for every UAV_A (the schedules that ignore the state), each with the per-link
    target given by q_inv = Q^-1(1 - P)."""
    phi, target = pl.phi, pl.target
    for j in range(phi.shape[0]):
        phi[j] = on
        target[j] = q_inv


@numba.njit(**_INLINE)
def allocate_scheduled(cc, pl):
    """The blocklength of every UAV_A the scheme scheduled (pl.phi): each of its three links
    gets the per-link target pl.target[j] = Q^-1(1 - P) (eq. 72; eq. 52 has P = P_req^(1/3) for
    all), and P^(c)_j is the product of the three success probabilities (eq. 37); no symbols
    and P^(c) = 0 for the others."""
    phi, theta, ps, cap_hit, p_cl, gamma = pl.phi, pl.theta, pl.ps, pl.cap_hit, pl.p_cl, pl.gamma
    target, triples, radio = pl.target, cc.triples, cc.radio
    for j in range(phi.shape[0]):
        p = 1.0
        for k in range(3):
            th, hit, p_k = 0.0, False, 0.0
            if phi[j]:
                th, hit, p_k = link_allocation(target[j], gamma[triples[j, k]], radio)
            theta[j, k] = th
            cap_hit[j, k] = hit
            ps[j, k] = p_k
            p *= p_k
        p_cl[j] = p


@numba.njit(**_INLINE)
def split_price(p, g0, g1, g2, radio):
    """(symbols, P^(c)) of one sensing at the overall target p over links at SNRs g0, g1, g2,
    split with the fewest symbols (:func:`scc.models.link_split.split_targets`), capped."""
    q0, q1, q2, _ = split_targets(p, g0, g1, g2, radio.data_bits, radio.cap)
    total, p_cl = 0.0, 1.0
    for q, g in ((q0, g0), (q1, g1), (q2, g2)):
        th, _, p_k = link_allocation(q, g, radio)
        total += th
        p_cl *= p_k
    return total, p_cl


@numba.njit(**_INLINE)
def allocate_split(cc, pl, j, p):
    """Row j of the plan for UAV_A j sensed at the overall target p, split over its three links
    with the fewest symbols (eq. 52 solved exactly): theta, cap hits, P^(s) of each link and
    P^(c) (eq. 37). Returns the symbols."""
    theta, ps, cap_hit, gamma, tri, radio = pl.theta, pl.ps, pl.cap_hit, pl.gamma, cc.triples[j], cc.radio
    q0, q1, q2, _ = split_targets(p, gamma[tri[0]], gamma[tri[1]], gamma[tri[2]],
                                  radio.data_bits, radio.cap)
    total, p_cl = 0.0, 1.0
    for k, q in enumerate((q0, q1, q2)):
        th, hit, p_k = link_allocation(q, gamma[tri[k]], radio)
        theta[j, k], cap_hit[j, k], ps[j, k] = th, hit, p_k
        total += th
        p_cl *= p_k
    pl.p_cl[j] = p_cl
    return total


@numba.njit(**_INLINE)
def allocate_nothing(pl, j):
    """Row j of the plan for an unscheduled UAV_A: no symbols, P^(c) = 0."""
    for k in range(3):
        pl.theta[j, k], pl.cap_hit[j, k], pl.ps[j, k] = 0.0, False, 0.0
    pl.p_cl[j] = 0.0


@numba.njit(cache=True, error_model="numpy")
def price_samples(gains, snr3, p, q_equal, exact, radio, symbols, success):
    """symbols[i], success[i]: the price of one sensing at the overall target p under the
    channel draws gains[i, k] = |h|^2 of its links of mean SNR snr3[k] (eq. 69), split equally
    (eq. 52: q_equal = Q^-1(1 - p^(1/3)) on each link) or, if `exact`, with the fewest symbols."""
    for i in range(gains.shape[0]):
        g0, g1, g2 = snr3[0] * gains[i, 0], snr3[1] * gains[i, 1], snr3[2] * gains[i, 2]
        if exact:
            symbols[i], success[i] = split_price(p, g0, g1, g2, radio)
            continue
        c, pc = 0.0, 1.0
        for g in (g0, g1, g2):
            th, _, p_k = link_allocation(q_equal, g, radio)
            c += th
            pc *= p_k
        symbols[i], success[i] = c, pc

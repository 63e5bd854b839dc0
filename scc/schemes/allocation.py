"""Blocklength allocation helpers shared by the schemes (eq. 37, 52, 70-72).

Numba reference-counts every array a helper takes, and it can prune those counts only in simple
code, so the helpers that run inside a scheme's loops take and return scalars; the loops write
the plan's arrays themselves. A scheme's ``plan`` takes the arrays it needs out of the records
once, at its top.
"""
from __future__ import annotations

import numba

from ..models.blocklength import allocate, success_probability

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

"""A beyond-paper scheme: the optimized scheme's schedule with eq. (52) solved exactly.

The schedule is :mod:`scc.schemes.optimized`'s (critical: sense at max(P_req, P_min) of eq. 49;
last free slot and one slot earlier: sense at P_req iff the price is at most
``defer_cost_ratio`` / ``early_cost_ratio`` times its mean; see
:func:`scc.schemes.optimized.window_decision`). What changes is the allocation and so the price:
each sensing's overall target P is split over its three links with the fewest symbols subject to
P_1 P_2 P_3 >= P (:func:`scc.models.link_split.split_targets`), where eq. (52) gives each link
P^(1/3). The cheap-slot decision prices a sensing with the exact split, and its mean-price table
(``table``) is the mean of that price over the Rayleigh fading (docs/schemes.md).
"""
from __future__ import annotations

import numba
import numpy as np

from ..models.blocklength import per_link_target, q_inverse
from ..records import RadioModel
from .allocation import allocate_nothing, allocate_split, price_samples
from .optimized import fill_ahead, window_decision, window_options

LATTICE_POINTS = 8192
"""Points of the rank-1 lattice rule over the three links' |h|^2 ~ Exp(1) of the mean table."""
LATTICE_GENERATOR = (1, 1571, 2837)
"""Its generating vector (each coordinate a full permutation of the n strata: coprime with n)."""


def lattice_gains(n: int = LATTICE_POINTS) -> np.ndarray:
    """(n, 3) |h|^2 of the three links at the points of a centred rank-1 lattice, mapped through
    the inverse Exp(1) distribution: every link's marginal is the midpoint rule on n strata of
    probability 1/n, so the additive part of a price (most of it) is integrated almost exactly
    and a capped deep fade (probability ~1/n per stratum) weighs at most cap / n."""
    i = np.arange(n)[:, None]
    u = ((i * np.array(LATTICE_GENERATOR)[None, :]) % n + 0.5) / n
    return -np.log1p(-u)


def table(sc, world, values: np.ndarray) -> np.ndarray:
    """(N_A, 1): the mean symbols of a sensing of each UAV_A at P_req, split exactly, over the
    Rayleigh fading of its three links (eq. 69)."""
    p = float(sc.scheme.success_rate)
    radio = RadioModel(float(sc.radio.data_bits), float(sc.radio.max_blocklength_symbols),
                       bool(sc.radio.integer_blocklength))
    gains = lattice_gains()
    q_equal = q_inverse(1.0 - per_link_target(p))
    symbols, success = np.empty(len(gains)), np.empty(len(gains))
    out = np.empty((world.n_uav, 1))
    for j in range(world.n_uav):
        snr3 = np.ascontiguousarray(world.mean_snr[world.triples[j]], dtype=float)
        price_samples(gains, snr3, p, q_equal, True, radio, symbols, success)
        out[j, 0] = symbols.mean()
    return out


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    phi, target, ahead = pl.phi, pl.target, pl.ahead
    mean_cost = sp.table
    fill_ahead(cc, st, pl)
    p_req, p_max, defer_ratio, early_ratio = window_options(sp)
    for j in range(phi.shape[0]):
        critical, p, ratio = window_decision(p_req, p_max, defer_ratio, early_ratio, ahead[j, 0],
                                             ahead[j, 1], ahead[j, 2], ahead[j, 3])
        target[j] = sp.q_inv            # the equal split's, for the record: the links differ
        phi[j] = critical or ratio > 0.0
        if phi[j]:
            symbols = allocate_split(cc, pl, j, p)
            phi[j] = critical or symbols <= ratio * mean_cost[j, 0]
        if not phi[j]:
            allocate_nothing(pl, j)

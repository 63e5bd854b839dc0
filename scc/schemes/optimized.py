"""A beyond-paper scheme: sense when the channels are cheap, within a window before the QoS
needs it, and with the reliability the QoS needs (the derivation is in docs/schemes.md).

Per UAV_A j and slot t, with g(Q) = max_m h^T Q h / sigma^2_dq,m over the UEs j serves (at most 1
iff Prop. 1's per-UAV condition (46) holds for the second moment Q), and Q^o_t+k the open-loop
second moment k slots ahead (eq. 29 with dt_c + k - 1, :func:`scc.models.stability.open_loop_moment_ahead`;
the scheme fills ``pl.ahead`` itself with :func:`scc.models.scheduling.look_ahead`):

* **critical**, g(Q^o_t+1) > 1 (without a success now, some UE's E{MSE} for t+1 may exceed
  MSE_req): sense, with the overall success target P = max(P_req, P_min), where
  P_min = (g_o - 1) / (g_o - g_c) is the smallest P^(c) meeting (49) for j's UEs, at most
  ``max_success_rate``;
* **last free slot**, g(Q^o_t+1) <= 1 < g(Q^o_t+2) (a failed sensing now costs no QoS yet):
  sense at P_req if the three links' blocklength at P_req now is at most ``defer_cost_ratio``
  times its mean over the Rayleigh fading (``table``), else wait for the critical slot;
* **one slot earlier**, g(Q^o_t+2) <= 1 < g(Q^o_t+3): sense at P_req only if that blocklength is
  at most ``early_cost_ratio`` times its mean (a cheap slot is worth a slightly shorter cycle);
* otherwise no sensing.

The three links of a sensed UAV_A get the same target P^(1/3) (eq. 52 with P for P_req).
The defaults were chosen on 10^5-slot runs of configs/paper.yaml with seeds 101-103 (not the
scenario's seed 2, on which the scheme is evaluated): 25 % fewer symbols than ``proposed`` at
about half its service failure rate (docs/schemes.md).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from ..models.blocklength import blocklength, per_link_target, q_inverse, q_inverse_compiled
from ..models.scheduling import look_ahead
from .allocation import allocate_scheduled
from ..scheme_registry import spec

_OPTIONS = tuple(spec("optimized").options)        # sp.values holds them in this order
DEFER_COST_RATIO = _OPTIONS.index("defer_cost_ratio")
EARLY_COST_RATIO = _OPTIONS.index("early_cost_ratio")
MAX_SUCCESS_RATE = _OPTIONS.index("max_success_rate")


def mean_link_symbols(q_inv: float, mean_snr: float, data_bits: float, cap: float) -> float:
    """E[min(theta, cap)] of one link over |h|^2 ~ Exp(1) (eq. 69, 72) for the per-link target
    given by q_inv, by quadrature."""
    def integrand(x: float) -> float:
        return min(blocklength(q_inv, mean_snr * x, data_bits), cap) * math.exp(-x)
    edge = 1.0 / mean_snr            # below ~ this the cap binds; split there for accuracy
    from scipy.integrate import quad        # here: a quarter second of every SIL process's start
    return quad(integrand, 0.0, edge, limit=200)[0] + quad(integrand, edge, np.inf, limit=200)[0]


def table(sc, world, values: np.ndarray) -> np.ndarray:
    """(N_A, 1): the mean symbols of each UAV_A's three links at P_req^(1/3) each."""
    qi = q_inverse(1.0 - per_link_target(sc.scheme.success_rate))
    d, cap = float(sc.radio.data_bits), float(sc.radio.max_blocklength_symbols)
    link = {i: mean_link_symbols(qi, world.mean_snr[i], d, cap) for i in range(world.n_beacon)}
    return np.array([[sum(link[int(i)] for i in world.triples[j])] for j in range(world.n_uav)])


@numba.njit(cache=True, inline="always", error_model="numpy")
def _symbols_now(q_inv, gamma, triple, radio):
    """Symbols the three links would need now at the per-link target of q_inv (capped)."""
    total = 0.0
    for k in range(3):
        total += min(blocklength(q_inv, gamma[triple[k]], radio.data_bits), radio.cap)
    return total


@numba.njit(cache=True, inline="always", error_model="numpy")
def fill_ahead(cc, st, pl):
    """pl.ahead[j] = g(Q^c_t+1), g(Q^o_t+1), ... of every UAV_A (:func:`look_ahead`)."""
    look_ahead(pl.ahead.shape[1] - 1, cc.a, cc.a_pred, cc.q_w, cc.served_h, cc.served_sigma2,
               cc.served_count, st.xbar, st.e, pl.qc, pl.qo, pl.ahead, pl.scratch)


@numba.njit(cache=True, inline="always", error_model="numpy")
def window_options(sp):
    """(P_req, max_success_rate, defer_cost_ratio, early_cost_ratio) of the scheme's options,
    read once per slot: the loop's helper takes scalars (scc.schemes.allocation's rule on
    reference counting)."""
    return (sp.p_req, sp.values[MAX_SUCCESS_RATE], sp.values[DEFER_COST_RATIO],
            sp.values[EARLY_COST_RATIO])


@numba.njit(cache=True, inline="always", error_model="numpy")
def window_decision(p_req, p_max, defer_ratio, early_ratio, g_c, g_1, g_2, g_3):
    """(critical, P, ratio) of a UAV_A from its QoS ratios g(Q^c_t+1), g(Q^o_t+1..3) (the
    module docstring): critical, sense at P = max(P_req, P_min) (eq. 49) at most p_max
    (``max_success_rate``); else sense at P_req iff the price is at most ratio x its mean
    (defer_ratio in the last free slot, early_ratio one slot earlier, 0: never)."""
    if g_1 > 1.0:                                                      # critical
        p = p_req
        if g_1 > g_c:
            p = max(p, (g_1 - 1.0) / (g_1 - g_c))                     # eq. (49) exactly
        return True, min(p, p_max), 0.0
    if g_2 > 1.0:                                                      # last free slot
        return False, p_req, defer_ratio
    if g_3 > 1.0:                                                      # one slot earlier
        return False, p_req, early_ratio
    return False, p_req, 0.0


@numba.njit(cache=True, error_model="numpy")
def plan(t, sp, cc, st, pl):
    triples, radio = cc.triples, cc.radio
    phi, target, gamma, ahead = pl.phi, pl.target, pl.gamma, pl.ahead
    mean_cost = sp.table
    fill_ahead(cc, st, pl)
    p_req, p_max, defer_ratio, early_ratio = window_options(sp)
    for j in range(phi.shape[0]):
        critical, p, ratio = window_decision(p_req, p_max, defer_ratio, early_ratio, ahead[j, 0],
                                             ahead[j, 1], ahead[j, 2], ahead[j, 3])
        target[j] = sp.q_inv
        if critical:
            phi[j] = True
            if p != sp.p_req:
                target[j] = q_inverse_compiled(1.0 - p ** (1.0 / 3.0))
        else:
            phi[j] = _symbols_now(sp.q_inv, gamma, triples[j], radio) <= ratio * mean_cost[j, 0]
    allocate_scheduled(cc, pl)

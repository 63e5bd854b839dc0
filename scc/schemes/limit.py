"""The causal limit: the fewest symbols per slot any scheme can spend on one UAV_A and still meet
the paper's per-UAV condition (46) with the scheme's success target (the derivation is in
docs/schemes.md, "The causal limit").

The model, per UAV_A j. After a successful sensing the open-loop moment grows deterministically
(eq. 13, 15, 29), so j may go ``window`` slots unsensed before it becomes *critical*
(g(Q^(o)_t+1) > 1, Prop. 1); in a critical slot it must be sensed, and a sensing whose three
reports do not all arrive leaves it critical. A sensing in slot t costs the three links'
blocklength at the target P_req^(1/3) each (eq. 52, 72, capped) under the slot's Rayleigh draws,
known before the decision (CSI, eq. 69) and independent from slot to slot, and succeeds with the
product of their P^(s) (eq. 37, 70); with ``exact_split`` the target is split over the links with
the fewest symbols instead (:mod:`scc.models.link_split`, the ``split`` scheme's allocation).
The long-run cost per slot is a renewal-reward ratio; with the price rho of a slot subtracted
(Dinkelbach), h_n, the least expected cost minus rho times the time to the next success from a
state with n free slots left, obeys

    h_0 = (E[c] - rho) / E[p]                               (critical: sense until a success)
    h_n = -rho + E[min(c + (1 - p) h_(n-1), h_(n-1))]       (free: sense iff c <= p h_(n-1))

and the limit rho* is the root of h_window(rho) = 0 (each cycle starts with ``window`` free
slots). The *oracle* limit is the same count for a scheme that knows every future slot's channels
(not the success draws): a dynamic programme along one sampled sequence of prices.

The window is taken at x_bar = 0 after the success (the predicted-mean term of eq. 29 removed),
the longest the state allows, so both figures are lower bounds for any causal scheme that senses
at the scheme's success target.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.optimize import brentq

from ..models.blocklength import per_link_target, q_inverse
from ..models.scheduling import qos_ratio
from ..models.stability import advance, open_loop_moment_ahead, propagate
from ..records import CcModel
from ..world import World
from .. import streams
from .allocation import price_samples

LONGEST_WINDOW = 10_000
"""Slots after which the search for a UAV_A's first critical slot gives up (an error)."""


@dataclass(frozen=True)
class Prices:
    """Samples of one sensing of a UAV_A in a slot: its symbols (the three links' blocklength)
    and its success probability (the product of the links' P^(s))."""

    symbols: np.ndarray
    success: np.ndarray

    def __post_init__(self) -> None:
        s = self.symbols
        if s.shape != self.success.shape or s.ndim != 1 or not s.size:
            raise ValueError("Prices: symbols and success must be 1-D arrays of one length")
        if np.any(self.success < 0.0) or np.any(self.success > 1.0) or self.success.mean() <= 0.0:
            raise ValueError("Prices: success probabilities must lie in [0, 1], not all 0")


@dataclass(frozen=True)
class Limit:
    """The limits of one UAV_A, in symbols per slot, and the policy that reaches the causal one:
    ``thresholds[n - 1]`` is the price at or below which it senses with n free slots left."""

    uav: int
    window: int                 # free slots after a success (0 for a UAV_A serving no UE)
    causal: float
    oracle: float
    thresholds: np.ndarray


def free_window(cc: CcModel, j: int) -> int | None:
    """The free slots after a successful sensing of UAV_A j (0-based) at x_bar = 0: the slots
    t+1, t+2, ... whose open-loop ratio g(Q^(o)) for the slot after them is at most 1, counted
    up to the first critical one (the prediction of eq. 13, 15 after a restart). None when j
    serves no UE (it is never critical)."""
    n = cc.served_count[j]
    if n == 0:
        return None
    h, s2 = cc.served_h[j, :n], cc.served_sigma2[j, :n]
    xbar, e = np.zeros(6), np.zeros((6, 6))          # x_bar stays 0 under A^(c) (eq. 13)
    advance(cc.a, cc.a_pred, cc.q_w, cc.r_eta[j], True, np.zeros(6), xbar, e)   # the success's slot
    work, out = np.zeros((6, 6)), np.zeros((2, 2))
    for k in range(LONGEST_WINDOW + 1):
        open_loop_moment_ahead(cc.a, cc.a_pred, cc.q_w, xbar, e, 1, work, out)
        if qos_ratio(h, s2, out) > 1.0:
            return k
        propagate(cc.a, cc.a_pred, cc.q_w, xbar, e)
    raise ValueError(f"UAV_A {j + 1} is not critical within {LONGEST_WINDOW} slots of a sensing")


def prices(cc: CcModel, j: int, success_rate: float, gains: np.ndarray,
           exact_split: bool = False) -> Prices:
    """The price of sensing UAV_A j at the overall target `success_rate` under the channel
    draws gains[i, k] = |h|^2 of its k-th UAV_B link (eq. 69, 72): P^(1/3) per link (eq. 52), or
    with `exact_split` the split of the target with the fewest symbols
    (:mod:`scc.models.link_split`)."""
    gains = np.ascontiguousarray(gains, dtype=float)
    symbols, success = np.empty(len(gains)), np.empty(len(gains))
    q_inv = q_inverse(1.0 - per_link_target(success_rate))
    price_samples(gains, np.ascontiguousarray(cc.mean_snr[cc.triples[j]]), float(success_rate),
                  q_inv, bool(exact_split), cc.radio, symbols, success)
    return Prices(symbols, success)


def values(p: Prices, window: int, rho: float) -> np.ndarray:
    """h_0 .. h_window of the module docstring's recursion at the price rho of a slot."""
    h = np.empty(window + 1)
    h[0] = (p.symbols.mean() - rho) / p.success.mean()
    for n in range(1, window + 1):
        h[n] = -rho + np.minimum(p.symbols + (1.0 - p.success) * h[n - 1], h[n - 1]).mean()
    return h


def causal_limit(p: Prices, window: int) -> float:
    """rho*: the least long-run symbols per slot of any causal scheme (the root of h_window)."""
    if window < 0:
        raise ValueError(f"a window of {window} slots")
    hi = p.symbols.mean() / p.success.mean()        # sensing every slot costs at most this
    return float(brentq(lambda rho: values(p, window, rho)[window], 0.0, hi, xtol=1e-10))


def causal_thresholds(p: Prices, window: int) -> np.ndarray:
    """The policy that reaches :func:`causal_limit`: with n free slots left, sense iff the price
    is at most thresholds[n - 1] = p h_(n-1) at rho* (for a price-independent p; in general
    iff c <= p h_(n-1) for the slot's own p)."""
    h = values(p, window, causal_limit(p, window))
    return p.success.mean() * h[:-1]


@numba.njit(cache=True, error_model="numpy")
def oracle_cost(symbols, success, window):
    """The least expected symbols over a known sequence of prices (symbols[s], success[s] of
    slot s) for a scheme that knows them all in advance, the run starting with `window` free
    slots: v[n] = expected cost from slot s on with n free slots left, backwards from the end
    (the success draws stay random)."""
    v = np.zeros(window + 1)
    nxt = np.zeros(window + 1)
    for s in range(symbols.shape[0] - 1, -1, -1):
        c, p = symbols[s], success[s]
        for n in range(window + 1):
            nxt[n] = v[n]
        nxt_renew = nxt[window]
        v[0] = c + p * nxt_renew + (1.0 - p) * nxt[0]
        for n in range(1, window + 1):
            skip = nxt[n - 1]
            sense = c + p * nxt_renew + (1.0 - p) * nxt[n - 1]
            v[n] = min(skip, sense)
    return v[window]


def oracle_limit(p: Prices, window: int) -> float:
    """The oracle's symbols per slot over the sampled sequence `p` (slot s = sample s)."""
    return float(oracle_cost(p.symbols, p.success, window)) / len(p.symbols)


def limits(world: World, cc: CcModel, success_rate: float, seed: int,
           samples: int = 200_000, exact_split: bool = False) -> list[Limit]:
    """The causal and oracle limits of every UAV_A of `world` at the scheme's success target,
    from `samples` slots of channel draws of the named stream ``causal_limit/uav{j}``; each
    sensing priced with the equal split of eq. (52), or with `exact_split` the exact one."""
    out = []
    for j in range(world.n_uav):
        gains = streams.limit_fading(seed, j + 1).take(samples)
        p = prices(cc, j, success_rate, gains, exact_split)
        w = free_window(cc, j)
        if w is None:                                  # serves no UE: never needs a sensing
            out.append(Limit(j + 1, 0, 0.0, 0.0, np.zeros(0)))
            continue
        rho = causal_limit(p, w)
        h = values(p, w, rho)
        out.append(Limit(j + 1, w, rho, oracle_limit(p, w), p.success.mean() * h[:-1]))
    return out

"""The optimized scheme (docs/schemes.md) branch by branch, on CC states whose place in the window
after a sensing is known, with prices and QoS ratios computed here from the paper's equations
(not the scheme's own helpers), and against the proposed scheme over long runs.

A state s slots into the window: x_bar = 0 and E = R_eta propagated s + 1 open-loop slots
(eq. 15), so n = W - s free slots are left (W = 7 on configs/paper.yaml for every UAV_A, checked
here): s = W - 1 is the last free slot, W - 2 one slot earlier, s >= W critical.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from scc import engine
from scc.cc_core import CcCore
from scc.config import with_scheme

P_REQ = 0.95
D_BITS, CAP = 256.0, 2000.0
UAV = 0                      # the UAV_A whose decisions are checked (0-based)


def _theta(p_link: float, gamma: np.ndarray) -> np.ndarray:
    """Eq. (72) in the paper's form 2D / {b + 2C - sqrt(b^2 + 4Cb)}, C = log2(1 + gamma),
    b = (V / D)(Q^-1(1 - P) / ln 2)^2, V = 1 - (1 + gamma)^-2, capped (MODEL_NOTES pitfall 3)."""
    c = np.log2(1.0 + gamma)
    v = 1.0 - (1.0 + gamma) ** -2
    b = v / D_BITS * (norm.isf(1.0 - p_link) / np.log(2.0)) ** 2
    return np.minimum(2.0 * D_BITS / (b + 2.0 * c - np.sqrt(b * b + 4.0 * c * b)), CAP)


def _price(w, j: int, gains: np.ndarray) -> float:
    """Symbols of UAV_A j's three links at P_req^(1/3) each under the slot's gains (eq. 52, 69)."""
    snr = w.mean_snr[w.triples[j]] * gains[w.triples[j]]
    return float(_theta(P_REQ ** (1 / 3), snr).sum())


def _mean_price(w, j: int) -> float:
    rng = np.random.default_rng(7)
    g = rng.standard_exponential((40_000, 3))
    snr = w.mean_snr[w.triples[j]] * g
    return float(_theta(P_REQ ** (1 / 3), snr).sum(axis=1).mean())


def _gains_at(w, j: int, ratio: float) -> np.ndarray:
    """One gain level for every UAV_B link at which UAV_A j's price is `ratio` x its mean."""
    target = ratio * _mean_price(w, j)
    lo, hi = 1e-3, 1e4                  # price falls with the gain
    for _ in range(200):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if _price(w, j, np.full(w.n_beacon, mid)) > target else (lo, mid)
    return np.full(w.n_beacon, np.sqrt(lo * hi))


def _state_e(w, j: int, s: int) -> np.ndarray:
    p = w.plant
    e = w.r_eta[j]
    for _ in range(s + 1):
        e = p.a @ e @ p.a.T + p.q_w
    return e


def _ratios(w, j: int, s: int) -> tuple[float, float, float]:
    """(g_c, g_1, g_2) of UAV_A j in state s at x_bar = 0: max_m h^T Q h / sigma^2 over its UEs
    (Prop. 1) with Q the position block of eq. (29): A^(c) E A^(c)T + (BK) R (BK)^T + Q_w,
    A E A^T + Q_w, and the latter one slot later."""
    p = w.plant
    n = w.served_count[j]
    h, s2 = w.served_h[j, :n], w.served_sigma2[j, :n]
    e = _state_e(w, j, s)

    def g(q):
        return max(float(hm @ q[:2, :2] @ hm) / v for hm, v in zip(h, s2))
    qo = p.a @ e @ p.a.T + p.q_w
    qc = p.a_cl @ e @ p.a_cl.T + w.f_cl[j] + p.q_w
    e2 = p.a @ e @ p.a.T + p.q_w
    return g(qc), g(qo), g(p.a @ e2 @ p.a.T + p.q_w)


def _plan(w, s: int, gains: np.ndarray):
    core = CcCore(w, "optimized")
    core.state.xbar[:] = 0.0
    for j in range(w.n_uav):
        core.state.e[j] = _state_e(w, j, s)
    return core.plan(0, gains)


@pytest.fixture(scope="module")
def window(paper_world):
    w, s = paper_world, 0
    while _ratios(w, UAV, s)[1] <= 1.0:
        s += 1
    assert s == 7                       # the window docs/schemes.md quotes
    return s


def test_the_mean_price_table_is_the_mean_of_eq72_over_rayleigh(paper_world):
    core = CcCore(paper_world, "optimized")
    assert core.params.table[UAV, 0] == pytest.approx(_mean_price(paper_world, UAV), rel=0.01)


@pytest.mark.parametrize("ratio, sensed", [(1.3, True), (1.7, False)])
def test_last_free_slot_senses_below_1_5_times_the_mean_price(paper_world, window, ratio, sensed):
    w = paper_world
    g_c, g_1, g_2 = _ratios(w, UAV, window - 1)
    assert g_1 <= 1.0 < g_2
    pl = _plan(w, window - 1, _gains_at(w, UAV, ratio))
    assert bool(pl.phi[UAV]) is sensed
    if sensed:                           # at P_req, not the critical slot's raised target
        assert pl.p_cl[UAV] == pytest.approx(P_REQ, rel=1e-9)


@pytest.mark.parametrize("ratio, sensed", [(0.7, True), (0.9, False), (1.3, False)])
def test_one_slot_earlier_senses_only_below_0_8_times_the_mean(paper_world, window, ratio, sensed):
    w = paper_world
    assert _ratios(w, UAV, window - 2)[2] <= 1.0
    pl = _plan(w, window - 2, _gains_at(w, UAV, ratio))
    assert bool(pl.phi[UAV]) is sensed


def test_earlier_in_the_window_it_never_senses(paper_world, window):
    """Two or more slots before the last free one, not even at a third of the mean price."""
    w = paper_world
    for s in range(window - 2):
        pl = _plan(w, s, _gains_at(w, UAV, 0.3))
        assert not pl.phi[UAV], s


@pytest.mark.parametrize("depth", [0, 3, 6])
def test_critical_senses_at_any_price_with_the_eq49_target(paper_world, window, depth):
    """A critical UAV_A is sensed even at five times the mean price, with P^(c) =
    max(P_req, P_min), P_min = (g_1 - 1) / (g_1 - g_c) (eq. 49 solved for P), at most 0.999,
    split equally over its three links; then P g_c + (1 - P) g_1 <= 1."""
    w = paper_world
    s = window + depth
    g_c, g_1, _ = _ratios(w, UAV, s)
    assert g_1 > 1.0
    p_min = (g_1 - 1.0) / (g_1 - g_c)
    want = min(max(P_REQ, p_min), 0.999)
    for ratio in (1.0, 5.0):
        pl = _plan(w, s, _gains_at(w, UAV, ratio))
        assert pl.phi[UAV]
        if not pl.cap_hit[UAV].any():
            assert pl.p_cl[UAV] == pytest.approx(want, rel=1e-9)
            assert pl.ps[UAV] == pytest.approx(np.full(3, want ** (1 / 3)), rel=1e-9)
    if depth:
        assert p_min > P_REQ                   # the deeper states do exercise eq. (49)
    if p_min < 0.999:
        assert want * g_c + (1 - want) * g_1 <= 1.0 + 1e-9


def test_optimized_spends_less_and_fails_less_than_proposed_over_long_runs(paper):
    """Two seeds of 10^5 slots each, common random numbers: the optimized scheme spends at most
    0.8 x the proposed scheme's symbols and has at most 0.9 x its service failures (measured
    0.75 and 0.55; a scheme failing three times as often, or at the proposed scheme's rate, fails
    this). Seeds fixed: the numbers are the same on every run."""
    sums = {}
    for scheme in ("proposed", "optimized"):
        ms = [engine.run(with_scheme(paper, scheme), slots=100_000, seed=s).metrics
              for s in (101, 102)]
        sums[scheme] = (sum(m["symbols_rate"] for m in ms),
                        sum(m["service_failure_rate"] for m in ms))
    assert sums["optimized"][0] <= 0.8 * sums["proposed"][0]
    assert 0 < sums["optimized"][1] <= 0.9 * sums["proposed"][1]

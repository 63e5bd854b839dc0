"""Eq. (52) solved exactly (scc.models.link_split) and the `split` scheme that allocates with it
(docs/schemes.md, "Unequal per-link targets"): the split against a brute force over (P_1, P_2)
with P_3 = P / (P_1 P_2), eq. (70) and (72) written out here (tests/test_optimized.py's
_theta), the product constraint, the cap, the scheme's mean-price table, its critical slot on a
CC state, and its long-run spending against the optimized scheme's."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from scc import engine
from scc.cc_core import CcCore
from scc.config import with_scheme
from scc.models.link_split import split_targets
from scc.records import CcModel
from scc.schemes.limit import prices

from .test_optimized import CAP, D_BITS, UAV, _ratios, _state_e, _theta

P = 0.95


def _success(theta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """Eq. (70)-(71): P^(s) = 1 - Q(ln 2 sqrt(theta / V) (log2(1 + gamma) - D / theta))."""
    v = 1.0 - (1.0 + gamma) ** -2
    return norm.cdf(np.log(2.0) * np.sqrt(theta / v) * (np.log2(1.0 + gamma) - D_BITS / theta))


def _split(p: float, gamma) -> tuple[np.ndarray, np.ndarray, bool]:
    """(theta, P^(s)) per link of the solver's split, theta by eq. (72) here (cap for q = inf)."""
    *q, met = split_targets(p, *map(float, gamma), D_BITS, CAP)
    g = np.asarray(gamma, float)
    theta = np.array([CAP if np.isinf(x) else _theta(norm.cdf(x), g[k]) for k, x in enumerate(q)])
    return theta, _success(theta, g), met


def _brute(p: float, gamma, n: int = 600) -> float:
    """The fewest symbols over a grid of the failure budgets eps_k = 1 - P_k of links 1 and 2
    (log-spaced), link 3 taking P_3 = p / (P_1 P_2); a link above the cap is infeasible."""
    g = np.asarray(gamma, float)
    eps = np.geomspace(1e-7, 1.0 - p, n)
    e1, e2 = np.meshgrid(eps, eps)
    p3 = p / ((1.0 - e1) * (1.0 - e2))
    ok = p3 < 1.0
    p3 = np.where(ok, p3, 0.5)

    def theta(pk, gk):                           # eq. (72) uncapped: inf above the cap
        t = _theta(pk, np.full_like(pk, gk))
        return np.where(t >= CAP, np.inf, t)
    total = theta(1.0 - e1, g[0]) + theta(1.0 - e2, g[1]) + theta(p3, g[2])
    capped_3 = _theta(np.array([0.99999]), np.array([g[2]]))[0] >= CAP
    if capped_3:                                  # link 3 may also sit at the cap
        reach3 = _success(np.array([CAP]), np.array([g[2]]))[0]
        t_cap = np.where((1.0 - e1) * (1.0 - e2) * reach3 >= p,
                         theta(1.0 - e1, g[0]) + theta(1.0 - e2, g[1]) + CAP, np.inf)
        total = np.minimum(total, t_cap)
    return float(np.min(np.where(ok, total, np.inf)))


def _gamma_at_cap(p_cap: float) -> float:
    """The SNR at which a link sent with the cap succeeds with p_cap (eq. 70), by bisection."""
    lo, hi = 1e-3, 10.0
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if _success(np.array([CAP]), np.array([mid]))[0] < p_cap else (lo, mid)
    return float(np.sqrt(lo * hi))


def test_equal_links_split_equally():
    """Three equal links: the equal split of eq. (52), P^(1/3) each; two equal links of three:
    the same target on both. Catches a solver that treats the links asymmetrically (a step
    written to the wrong link)."""
    *q, met = split_targets(P, 30.0, 30.0, 30.0, D_BITS, CAP)
    assert met and q == pytest.approx([norm.isf(1.0 - P ** (1 / 3))] * 3, abs=1e-9)
    *q, met = split_targets(P, 30.0, 5.0, 30.0, D_BITS, CAP)
    assert met and q[0] == pytest.approx(q[2], abs=1e-9) and q[1] < q[0]


@pytest.mark.parametrize("gamma", [(200.0, 20.0, 20.0), (50.0, 50.0, 5.0), (3.0, 40.0, 400.0)])
def test_the_split_is_the_brute_force_optimum_and_the_worse_link_fails_more(gamma):
    """The solver's symbols are the least over a 600 x 600 grid of (P_1, P_2) (to the grid's
    resolution), and the worse a link, the larger its share 1 - P_k of the failure budget: a
    symbol buys more reliability on a good link (d theta / d q ~ C^-3/2). Catches a wrong
    marginal (stationarity on d theta / d q instead of d theta / d log P, a wrong f')."""
    theta, ps, met = _split(P, gamma)
    assert met
    best = _brute(P, gamma)
    assert best - 1e-2 <= theta.sum() <= best + 1e-9
    share = (1.0 - ps)[np.argsort(gamma)]         # worst link first
    assert np.all(np.diff(share) <= 1e-12) and share[0] > 1.5 * share[-1]


def test_the_product_meets_the_target_and_never_costs_more_than_the_equal_split():
    """600 Rayleigh triples (mean SNR 50, some deep fades) at P = 0.7, 0.95, 0.999: where no link
    reaches the cap, P^(c) = prod P^(s)_k (eq. 37, 70 here) equals P within 1e-9 (not above it:
    spare reliability is spare symbols) and the symbols are at most the equal split's. Catches a
    Newton stopped early, a residual with the wrong sign, a split converging elsewhere."""
    rng = np.random.default_rng(3)
    checked = 0
    for i in range(600):
        gamma = 50.0 * rng.standard_exponential(3)
        p = (0.7, 0.95, 0.999)[i % 3]
        equal = _theta(np.full(3, p ** (1 / 3)), gamma)
        theta, ps, met = _split(p, gamma)
        if not met or np.any(theta >= CAP) or np.any(equal >= CAP):
            continue
        checked += 1
        assert abs(np.prod(ps) - p) <= 1e-9 * p, (gamma, p)
        assert theta.sum() <= equal.sum() + 1e-9, (gamma, p)
    assert checked > 570


def test_a_faded_link_takes_the_failure_budget_and_the_cap_binds_only_when_it_must():
    """Two links at SNR 50 and one in a fade. (a) At the cap the faded link reaches 0.975 <
    P^(1/3): the equal split caps it and misses P (P^(c) = 0.942), the exact split meets P below
    the cap with the faded link near P. (b) At the cap it reaches 0.9505: the optimum sends it
    with the cap (q = inf) and the two good links make up P / 0.9505 (brute force with the cap).
    (c) Three faded links whose capped product is below P: no split meets P; the equal split and
    False. Catches a capped link counted at its uncapped target, a missing feasibility test."""
    g = (50.0, 50.0, _gamma_at_cap(0.975))
    assert _theta(np.array([P ** (1 / 3)]), np.array([g[2]]))[0] == CAP      # equal split caps
    assert _success(np.array([CAP]), np.array([g[2]]))[0] * (P ** (2 / 3)) < P - 0.005
    theta, ps, met = _split(P, g)
    assert met and theta[2] < CAP and np.prod(ps) == pytest.approx(P, abs=1e-9)
    assert ps[2] < 0.951
    g = (50.0, 50.0, _gamma_at_cap(0.9505))
    *q, met = split_targets(P, *g, D_BITS, CAP)
    assert met and np.isinf(q[2]) and np.isfinite(q[0]) and np.isfinite(q[1])
    theta, ps, _ = _split(P, g)
    assert np.prod(ps) == pytest.approx(P, abs=1e-9)
    best = _brute(P, g)
    assert best - 1e-2 <= theta.sum() <= best + 1e-9
    bad = _gamma_at_cap(0.98)
    *q, met = split_targets(P, bad, bad, bad, D_BITS, CAP)
    assert not met and q == pytest.approx([norm.isf(1.0 - P ** (1 / 3))] * 3, abs=1e-9)


def test_the_mean_price_table_is_the_exact_split_price(paper_world):
    """The split scheme's table is the mean over the Rayleigh fading of the exact split's price,
    not the equal split's: the two tables differ by the mean saving, measured here on common
    Monte-Carlo draws (the optimized scheme's table is the equal split's by quadrature)."""
    w, cc = paper_world, CcModel.build(paper_world, True)
    gains = np.random.default_rng(8).standard_exponential((50_000, 3))
    saving = (prices(cc, UAV, P, gains, True).symbols - prices(cc, UAV, P, gains).symbols).mean()
    assert saving < -1.0                          # about 1.7 of 236 symbols per sensing
    got = CcCore(w, "split").params.table[UAV, 0] - CcCore(w, "optimized").params.table[UAV, 0]
    assert got == pytest.approx(saving, abs=0.15)


def test_a_critical_faded_sensing_meets_the_eq49_target_the_equal_split_misses(paper_world):
    """A critical UAV_A (three slots past its window, x_bar = 0) with one of its links in a fade
    where the cap reaches between P and P^(1/3) of the eq. (49) target P: `split` senses it at P^(c) = max(P_req, P_min) of eq. (49) exactly, with fewer symbols
    than three links at the cap, where `optimized` (equal split) caps that link and falls short.
    Catches the split scheme sensing a critical UAV_A at P_req or at the equal split."""
    w = paper_world
    s = 10
    g_c, g_1, _ = _ratios(w, UAV, s)
    want = min(max(P, (g_1 - 1.0) / (g_1 - g_c)), 0.999)
    assert g_1 > 1.0 and want > P
    gains = np.full(w.n_beacon, 1.0)
    faded = w.triples[UAV][2]
    gains[faded] = _gamma_at_cap(want ** (2 / 3)) / w.mean_snr[faded]
    plans = {}
    for scheme in ("optimized", "split"):
        core = CcCore(w, scheme)
        core.state.xbar[:] = 0.0
        for j in range(w.n_uav):
            core.state.e[j] = _state_e(w, j, s)
        pl = core.plan(0, gains)
        plans[scheme] = (bool(pl.phi[UAV]), float(pl.p_cl[UAV]), pl.theta[UAV].copy(),
                         pl.cap_hit[UAV].copy())
    (on_o, p_o, _, hit_o), (on_s, p_s, th_s, hit_s) = plans["optimized"], plans["split"]
    assert on_o and on_s
    assert hit_o[2] and p_o < want - 1e-4
    assert p_s == pytest.approx(want, abs=1e-9) and not hit_s.any() and th_s[2] < CAP


def test_split_spends_less_than_optimized_over_long_runs(paper):
    """Two seeds of 10^5 slots: `split` spends fewer symbols than `optimized` (measured 0.24 %
    fewer on each of seeds 1-8) at a service failure within 15 % of its (measured +2.4 % over
    seeds 1-8, inside the seeds' spread). Catches a split that costs more than the equal one, or
    a scheme that saves by missing the target. Seeds fixed: the numbers are the same every run."""
    sums = {}
    for scheme in ("optimized", "split"):
        ms = [engine.run(with_scheme(paper, scheme), slots=100_000, seed=s).metrics for s in (1, 2)]
        sums[scheme] = (sum(m["symbols_rate"] for m in ms), sum(m["service_failure_rate"] for m in ms))
    assert sums["split"][0] < 0.999 * sums["optimized"][0]
    assert 0 < sums["split"][1] <= 1.15 * sums["optimized"][1]

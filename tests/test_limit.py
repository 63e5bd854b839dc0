"""The causal limit (scc.schemes.limit, docs/schemes.md "The causal limit"): hand-derived small
cases, a Monte-Carlo run of the policy it names against the value it claims, the window against
an independent evaluation of eq. (29), and the paper's scenario between its oracle and the
optimized scheme's measured spending."""
from __future__ import annotations

import numpy as np
import pytest

from scc import engine
from scc.config import with_scheme
from scc.records import CcModel
from scc.schemes.limit import (Prices, causal_limit, causal_thresholds, free_window, limits,
                               oracle_cost, oracle_limit, values)


def _prices(symbols, success):
    return Prices(np.asarray(symbols, float), np.asarray(success, float))


def test_two_price_window_of_one_senses_only_the_cheap_free_slot():
    """Prices 1 or 5 (equally likely), sure success, one free slot after a success. Sensing in
    the free slot only at price 1: a cycle is 1 slot at cost 1 or 2 slots at E[c] = 3, so
    (0.5 + 1.5) / (0.5 + 1) = 4/3; always sensing costs 3, never 3/2."""
    p = _prices([1.0, 5.0], [1.0, 1.0])
    assert causal_limit(p, 1) == pytest.approx(4 / 3, abs=1e-9)
    tau = causal_thresholds(p, 1)
    assert tau.shape == (1,) and 1.0 <= tau[0] < 5.0


def test_an_unreliable_sensing_is_not_worth_the_free_slot():
    """Price 1, success 1/2, one free slot. Skipping it: cycle 1 + 2 slots (geometric retries in
    the critical state) at cost 2, so 2/3; sensing in it: 2 slots at cost 2, so 1. A recursion
    that forgot the free slot's time (or the retries) gives 1 or 1/2."""
    p = _prices([1.0], [0.5])
    assert causal_limit(p, 1) == pytest.approx(2 / 3, abs=1e-9)
    assert causal_limit(p, 0) == pytest.approx(1.0, abs=1e-9)   # always critical: every slot
    assert causal_thresholds(p, 1)[0] < 1.0                       # i.e. never sense when free


def test_the_limit_falls_with_the_window():
    p = _prices(np.linspace(100.0, 400.0, 31), np.full(31, 0.95))
    got = [causal_limit(p, w) for w in range(6)]
    assert all(a > b for a, b in zip(got, got[1:]))


def test_oracle_on_a_known_sequence():
    """Prices 5 1 5 5 1 5, sure success, one free slot: a sensing at least every second slot,
    the first by slot 1 and the last from slot 4 on; the cheapest is {1, 3, 4} (or {1, 2, 4}),
    1 + 5 + 1 = 7."""
    c = np.array([5.0, 1.0, 5.0, 5.0, 1.0, 5.0])
    assert oracle_cost(c, np.ones(6), 1) == pytest.approx(7.0)
    assert oracle_cost(c, np.ones(6), 0) == pytest.approx(22.0)      # every slot
    assert oracle_cost(c, np.ones(6), 5) == pytest.approx(1.0)       # slot 5 is critical
    assert oracle_cost(c, np.ones(6), 6) == pytest.approx(0.0)       # the run ends first


def test_oracle_equals_the_causal_limit_when_the_future_holds_no_news():
    """Constant prices: knowing the future buys nothing (up to the run's end)."""
    n = 100_000
    p = _prices(np.ones(n), np.full(n, 0.5))
    assert oracle_limit(p, 1) == pytest.approx(2 / 3, rel=1e-3)


def _simulate(p: Prices, window: int, tau: np.ndarray, slots: int, rng) -> float:
    """Run the threshold policy: with n free slots left sense iff the price <= tau[n - 1], in a
    critical slot always; a success restarts the window (written apart from the recursion)."""
    n, cost = window, 0.0
    picks = rng.integers(0, len(p.symbols), slots)
    draws = rng.random(slots)
    for s in range(slots):
        c, q = p.symbols[picks[s]], p.success[picks[s]]
        sense = n == 0 or c <= tau[n - 1]
        if sense:
            cost += c
            if draws[s] < q:
                n = window
                continue
        n = max(n - 1, 0)
    return cost / slots


def test_the_policy_reaches_the_limit_and_others_do_not_beat_it():
    """Monte Carlo: the thresholds the limit names spend the limit per slot (within 4 standard
    errors), and shifted thresholds spend more."""
    rng = np.random.default_rng(11)
    sym = 100.0 + 200.0 * rng.random(4000)
    p = _prices(sym, np.full(4000, 0.9))
    window = 3
    rho, tau = causal_limit(p, window), causal_thresholds(p, window)
    slots = 300_000
    got = _simulate(p, window, tau, slots, np.random.default_rng(12))
    se = sym.std() * np.sqrt(0.5 / slots) * 2            # a generous standard error per slot
    assert abs(got - rho) < 4 * se
    for shift in (-40.0, 40.0):
        other = _simulate(p, window, tau + shift, slots, np.random.default_rng(12))
        assert other > rho + 4 * se


def test_values_at_the_limit_end_a_cycle_at_zero():
    p = _prices([1.0, 5.0], [1.0, 0.8])
    h = values(p, 2, causal_limit(p, 2))
    assert h[2] == pytest.approx(0.0, abs=1e-7)
    assert h[0] > h[1] > h[2]                             # a longer window is worth more


def test_free_window_against_eq29_by_hand(paper_world):
    """The window after a sensing, from eq. (15) and (29) written out here with numpy (x_bar = 0,
    so Q^(o) is the position block of A E A^T + Q_w): the slots before the first one whose
    ratio max_m h^T Q h / sigma^2 exceeds 1."""
    cc = CcModel.build(paper_world, True)
    for j in range(paper_world.n_uav):
        n = cc.served_count[j]
        h, s2 = cc.served_h[j, :n], cc.served_sigma2[j, :n]
        e = cc.a @ cc.r_eta[j] @ cc.a.T + cc.q_w
        k = 0
        while True:
            q = (cc.a @ e @ cc.a.T + cc.q_w)[:2, :2]
            if max(hm @ q @ hm / s for hm, s in zip(h, s2)) > 1.0:
                break
            e = cc.a @ e @ cc.a.T + cc.q_w
            k += 1
        assert free_window(cc, j) == k


def test_paper_limits_lie_between_the_oracle_and_the_schemes(paper, paper_world):
    """configs/paper.yaml: oracle < causal limit < what the optimized scheme spends (a scheme
    below the limit would be a bug in one of them); the limit is the same for every UAV_A up
    to the Monte Carlo (their triples' mean SNRs are alike)."""
    cc = CcModel.build(paper_world, True)
    lim = limits(paper_world, cc, paper.scheme.success_rate, paper.seed, samples=50_000)
    causal = np.array([x.causal for x in lim])
    oracle = np.array([x.oracle for x in lim])
    assert np.all(oracle < causal)
    assert causal.std() < 0.02 * causal.mean()
    m = engine.run(with_scheme(paper, "optimized"), slots=20_000).metrics
    assert causal.mean() / paper.dynamics.slot_s < m["symbols_rate"] < 1.2 * causal.mean()


def test_prices_refuse_bad_samples():
    with pytest.raises(ValueError, match="success"):
        _prices([1.0], [1.5])
    with pytest.raises(ValueError, match="one length"):
        _prices([1.0, 2.0], [1.0])


def test_cli_prints_the_limits_as_json(capsys):
    """`scc limit --json`: one object, a row per UAV_A whose mean is the headline figure, and
    the windows of the scenario; a bad --set is one line and exit 2."""
    import json
    from scc.cli import main
    assert main(["limit", "configs/paper.yaml", "--json", "--samples", "20000"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["per_uav"]
    assert len(rows) == 8 and {r["window_slots"] for r in rows} == {7}
    assert out["causal_symbols_per_uav_s"] == pytest.approx(
        np.mean([r["causal_symbols_per_s"] for r in rows]))
    assert 20 < out["oracle_symbols_per_uav_s"] < out["causal_symbols_per_uav_s"] < 30
    assert main(["limit", "configs/paper.yaml", "--set", "scheme.success_rate=2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scheme.success_rate" in err[0]

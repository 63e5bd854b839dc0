"""UE positioning (eq. 16-23) and its MSE under UAV_A control error (eq. 32-39)."""
import itertools

import numpy as np
import pytest

from scc import engine
from scc.models.positioning import UeGeometry, expected_mse, projected_threshold, projected_variance, threshold
from scc.models.sensing import ils_fix


def test_expected_mse_sums_all_events():
    rng = np.random.default_rng(5)
    s = rng.normal(size=(2, 3))
    d_cl, d_ol, p = rng.uniform(0, 5, 3), rng.uniform(5, 50, 3), rng.uniform(0, 1, 3)
    total = 0.0
    for modes in itertools.product([0, 1], repeat=3):            # eq. (38), (39) by hand
        d = np.where(np.array(modes) == 1, d_cl, d_ol)
        prob = np.prod(np.where(np.array(modes) == 1, p, 1 - p))
        total += prob * (2.0 + np.trace(s @ np.diag(d) @ s.T))   # eq. (35), (36)
    assert expected_mse(s, 2.0, d_cl, d_ol, p) == pytest.approx(total, rel=1e-12)
    # and it is linear in each UAV_A's expected projected variance (eq. 42, 43)
    lin = 2.0 + np.sum((s**2).sum(0) * (p * d_cl + (1 - p) * d_ol))
    assert expected_mse(s, 2.0, d_cl, d_ol, p) == pytest.approx(lin, rel=1e-12)


def test_projection_and_thresholds():
    q = np.array([[4.0, 1.0], [1.0, 9.0]])
    h = np.array([0.6, 0.8])
    assert projected_variance(h, q) == pytest.approx(h @ q @ h)
    assert threshold(100, 1.0, 2.5) == 97.5
    assert projected_threshold(100, 1.0, 2.5) == pytest.approx(97.5 / 2.5)


def test_prop1_sufficient_condition():
    """Eq. (46) for every serving UAV_A implies eq. (45) (App. D)."""
    rng = np.random.default_rng(2)
    hps = np.array([[500.0, 0], [-300, 400], [-200, -450]])
    geo = UeGeometry.at(np.array([20.0, 30.0]), hps, 50.0)
    sig2 = projected_threshold(100.0, 1.0, geo.trace_p)
    for _ in range(200):
        d = rng.uniform(0, sig2, 3)                                # each meets (46)
        assert np.trace(geo.s @ np.diag(d) @ geo.s.T) <= 100.0 - geo.trace_p + 1e-9


def test_ils_converges_with_cap():
    hps = np.array([[500.0, 0], [-300, 400], [-200, -450]])
    p = np.array([40.0, -25.0])
    r = np.sqrt(((hps - p) ** 2).sum(1) + 50.0**2)
    out = np.empty(2)
    it = ils_fix(r, hps, 50.0, hps.mean(0), 1e-9, 50, out)
    np.testing.assert_allclose(out, p, atol=1e-6)
    assert it < 10
    assert ils_fix(r, hps, 50.0, hps.mean(0), 1e-12, 2, out) == 2   # the cap stops it


@pytest.mark.parametrize("scheme", ["proposed", "continuous", "periodic"])
def test_realised_ils_errors_agree_with_theory(paper, paper_world, scheme):
    """Realised errors rarely exceed 3 sqrt(E[MSE]) (Sec. V-A); eq. (29) is a second moment
    around the CC's estimate, so the theory is at or above the realised mean square error."""
    res = engine.run(paper, slots=4000, seed=3, scheme=scheme, traces=True, world=paper_world)
    mse, err = res.traces["exp_mse"], res.traces["ils_err"]
    assert np.mean(err > 3 * np.sqrt(mse)) < 2e-3
    ratio = np.mean(err**2) / np.mean(mse)
    assert 0.5 < ratio < 1.15, ratio


def test_linear_start_is_exact_for_exact_ranges_and_falls_back_when_collinear():
    """linear_start (the ILS's start, docs/model-notes.md): with exact ranges to three anchors at
    50 m above, the differenced squared ranges give the UE's position itself; for collinear
    anchors (no 2-D solution) it returns the guess."""
    from scc.models.sensing import linear_start
    anchors = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [50.0, 0.0]])
    ue, dz = np.array([30.0, 40.0]), 50.0
    idx = np.array([0, 1, 2])
    ranges = np.sqrt(((anchors[idx] - ue) ** 2).sum(axis=1) + dz * dz)
    assert linear_start(ranges, anchors, idx, -7.0, 9.0) == pytest.approx((30.0, 40.0), abs=1e-9)
    line = np.array([0, 1, 3])
    r_line = np.sqrt(((anchors[line] - ue) ** 2).sum(axis=1) + dz * dz)
    assert linear_start(r_line, anchors, line, -7.0, 9.0) == (-7.0, 9.0)


def test_ils_from_the_linear_start_reaches_the_centroid_starts_fix_in_fewer_steps(paper_world):
    """Noisy ranges of every UE of the paper's scenario: the ILS from linear_start ends within
    the tolerance of the ILS from the centroid of the serving HPs, in fewer iterations."""
    from scc.models.sensing import ils_solve_many
    w = paper_world
    h = float(w.scenario.geometry.altitude_m)
    rng = np.random.default_rng(3)
    r = np.array([[np.hypot(np.hypot(*(w.hps[j] - w.ues[m])), h) for j in w.serving[m]]
                  for m in range(w.n_ue)]) + rng.normal(0.0, 1.0, (w.n_ue, w.serving.shape[1]))
    fix, it, going = np.zeros((w.n_ue, 2)), np.zeros(w.n_ue, np.int64), np.zeros(w.n_ue, np.bool_)
    ils_solve_many(r, w.hps, w.serving, h, w.ue_guess, 1e-4, 20, fix, it, going)
    centroid = np.array([ils_fix(r[m], w.hps[w.serving[m]], h, w.ue_guess[m], 1e-4, 20,
                                 np.zeros(2)) for m in range(w.n_ue)])
    ref = np.zeros((w.n_ue, 2))
    for m in range(w.n_ue):
        ils_fix(r[m], w.hps[w.serving[m]], h, w.ue_guess[m], 1e-4, 20, ref[m])
    assert np.abs(fix - ref).max() < 1e-4
    assert it.sum() < centroid.sum() and it.max() <= 3

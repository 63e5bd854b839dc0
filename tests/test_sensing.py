"""State sensing (eq. 2-10) and anchor selection by minimum HDOP."""
import numpy as np

from scc.models.geometry import hdop, min_hdop_subset, range_jacobian
from scc.models.sensing import crlb, estimate_state, ils_fix, measure_kinematics, measure_ranges, noise_cov


def symmetric_beacons(r=1500.0):
    ang = np.deg2rad([90, 210, 330])
    return r * np.column_stack([np.cos(ang), np.sin(ang)])


def test_crlb_hand_value_for_symmetric_triangle():
    # three horizontal unit vectors 120 deg apart: H^T H = 1.5 I -> CRLB = sigma^2 / 1.5 I
    c = crlb(np.zeros(2), symmetric_beacons(), 50.0, 2.0)
    np.testing.assert_allclose(c, np.eye(2) * 2.0 / 1.5, atol=1e-12)
    r = noise_cov(c, 0.5, 0.1)
    np.testing.assert_allclose(np.diag(r), [4 / 3, 4 / 3, 0.25, 0.25, 0.01, 0.01])


def test_ml_recovers_position_from_exact_ranges():
    b = symmetric_beacons()
    q = np.array([12.0, -7.5])
    ranges = np.linalg.norm(b - q, axis=1)
    out = np.empty(2)
    it = ils_fix(ranges, b, 0.0, np.zeros(2), 1e-9, 50, out)
    np.testing.assert_allclose(out, q, atol=1e-6)
    assert it < 10


def test_ml_error_covariance_approaches_crlb():
    rng = np.random.default_rng(7)
    b, hp, sigma = symmetric_beacons(), np.array([30.0, 40.0]), 1.0
    errs = []
    est = np.empty(6)
    for _ in range(4000):
        q = hp + rng.normal(scale=5, size=2)
        r = np.empty(3)
        measure_ranges(q, b, sigma, rng.normal(size=3), r)
        estimate_state(r, np.zeros(4), b, hp, 1e-8, 30, est)
        errs.append(hp + est[:2] - q)
    cov = np.cov(np.array(errs).T)
    np.testing.assert_allclose(cov, crlb(hp, b, 50, sigma**2), rtol=0.1, atol=0.03)


def test_measurements_are_float32_and_noisy_as_eq8():
    rng = np.random.default_rng(1)
    x = np.array([1.0, 2.0, 0.3, -0.2, 0.05, 0.0])
    out = np.empty(4)
    samples = []
    for _ in range(20000):
        measure_kinematics(x, 0.5, 0.1, rng.normal(size=4), out)
        samples.append(out.copy())
    s = np.array(samples)
    assert np.all(s == s.astype(np.float32))
    np.testing.assert_allclose(s.mean(0), x[2:], atol=0.01)
    np.testing.assert_allclose(s.std(0), [0.5, 0.5, 0.1, 0.1], rtol=0.03)


def test_min_hdop_picks_the_spread_triple():
    anchors = np.array([[1000, 0], [-500, 866], [-500, -866], [990, 50], [995, -40.0]])
    assert min_hdop_subset(np.zeros(2), 0.0, anchors, 0.0, 3) == (0, 1, 2)
    h = range_jacobian(np.zeros(2), 0.0, anchors[[0, 3, 4]], 0.0)
    assert hdop(h) > 10 * hdop(range_jacobian(np.zeros(2), 0.0, anchors[:3], 0.0))


def test_ue_jacobian_includes_height():
    h = range_jacobian(np.zeros(2), 0.0, np.array([[50.0, 0.0]]), 50.0)
    np.testing.assert_allclose(h, [[-1 / np.sqrt(2), 0]])


def test_paper_world_triples_and_serving(paper_world):
    w = paper_world
    assert w.triples.shape == (8, 3) and w.serving.shape == (15, 3)
    assert sorted(w.serving[0] + 1) == [4, 6, 7]           # UE 1 as in Fig. 10-11
    # every choice is a minimum-HDOP subset
    for j, q in enumerate(w.hps):
        assert tuple(w.triples[j]) == min_hdop_subset(q, 50, w.beacons, 50, 3)
    assert np.allclose(np.linalg.norm(w.beacons, axis=1), 2000)
    assert np.allclose(np.linalg.norm(w.bss - w.beacons, axis=1), 1000)
    assert np.all(np.abs(w.ues) <= 500)

"""Scheduling rule (eq. 50-51) and benchmark schemes."""
import numpy as np

from scc.scheduling import CONTINUOUS, NONE, PERIODIC, PROPOSED, kappa, scheduled


def test_kappa_is_max_gap_over_served_ues():
    h = np.array([[1.0, 0.0], [0.0, 1.0]])
    sig2 = np.array([10.0, 30.0])
    qo = np.diag([7.0, 20.0])
    # gaps: 7 - 0.64*10 = 0.6, 20 - 0.64*30 = 0.8
    assert abs(kappa(h, sig2, 0.64, qo) - 0.8) < 1e-12
    assert kappa(h[:0], sig2[:0], 0.64, qo) == -np.inf


def test_schemes():
    assert scheduled(PROPOSED, 0.0, 5, 7) and not scheduled(PROPOSED, -1e-9, 5, 7)
    assert all(scheduled(CONTINUOUS, -1.0, t, 7) for t in range(10))
    assert [t for t in range(30) if scheduled(PERIODIC, 5.0, t, 7)] == [0, 7, 14, 21, 28]
    assert not any(scheduled(NONE, 5.0, t, 7) for t in range(10))

"""Stability prediction (eq. 24-30): recursion vs. the sums of eq. (29), and Monte Carlo."""
import numpy as np
import pytest

from scc.models.stability import advance, predicted_position_moments


def eq29(p, r_eta, xhat, dt_c):
    """Eq. (13), (28), (29) literally: returns (Q^(c)_x, Q^(o)_x) at t+1, dt_c >= 1."""
    a, bk, ac, q = p.a, p.b @ p.k, p.a_cl, p.q_w
    mp = np.linalg.matrix_power
    xbar = mp(ac, dt_c) @ xhat
    c = sum(mp(a, k) @ bk @ mp(ac, dt_c - k - 1) for k in range(dt_c)) - mp(ac, dt_c)
    mean = np.outer(ac @ xbar, ac @ xbar)
    qc = (mean + (ac @ c) @ r_eta @ (ac @ c).T + bk @ r_eta @ bk.T
          + sum((ac @ mp(a, k)) @ q @ (ac @ mp(a, k)).T for k in range(dt_c)) + q)
    qo = (mean + (a @ c) @ r_eta @ (a @ c).T
          + sum(mp(a, k) @ q @ mp(a, k).T for k in range(dt_c + 1)))
    return qc, qo


@pytest.mark.parametrize("dt_c", [1, 2, 5, 9])
def test_recursion_equals_eq29(paper_world, dt_c):
    w, p = paper_world, paper_world.plant
    r_eta, xhat = w.r_eta[3], np.array([3.0, -2.0, 0.4, 0.1, 0.02, -0.01])
    xbar, e = np.zeros(6), np.zeros((6, 6))
    advance(p.a, p.a_cl, p.q_w, r_eta, True, xhat, xbar, e)     # success at t - dt_c
    for _ in range(dt_c - 1):
        advance(p.a, p.a_cl, p.q_w, r_eta, False, xhat, xbar, e)
    qc2, qo2 = np.empty((2, 2)), np.empty((2, 2))
    predicted_position_moments(p.a, p.a_cl, w.f_cl[3], p.q_w, xbar, e, qc2, qo2)
    qc, qo = eq29(p, r_eta, xhat, dt_c)
    np.testing.assert_allclose(qc2, qc[:2, :2], rtol=1e-10)
    np.testing.assert_allclose(qo2, qo[:2, :2], rtol=1e-10)


def test_bracket_of_eq28_telescopes_to_minus_a_power(paper_world):
    p = paper_world.plant
    mp = np.linalg.matrix_power
    for d in (1, 3, 6):
        c = sum(mp(p.a, k) @ p.b @ p.k @ mp(p.a_cl, d - k - 1) for k in range(d)) - mp(p.a_cl, d)
        np.testing.assert_allclose(c, -mp(p.a, d), atol=1e-9)


@pytest.mark.parametrize("pattern", ["CL", "OOOCL", "OOOOOO"])
def test_monte_carlo_second_moment_matches_eq29(paper_world, pattern):
    """Given the estimate x^ at the last success, draw eta and w, run the fixed pattern
    (dt_c - 1 open-loop slots, then CL or OL in slot t) and compare E{x x^T} at t+1."""
    w, p = paper_world, paper_world.plant
    r_eta = w.r_eta[0]
    rng = np.random.default_rng(11)
    n = 40000
    xhat0 = np.array([4.0, -3.0, 0.5, 0.2, 0.0, 0.0])
    mode = pattern[-2:] if pattern.endswith("CL") else "OL"
    dt_c = len(pattern) - 1 if mode == "CL" else len(pattern)
    le, lw = np.linalg.cholesky(r_eta), p.q_w_chol
    x = xhat0 - rng.standard_normal((n, 6)) @ le.T          # true state: x = x^ - eta
    u = xhat0 @ p.k.T
    x = x @ p.a.T + u @ p.b.T + rng.standard_normal((n, 6)) @ lw.T   # CL slot of the success
    xbar = p.a_cl @ xhat0
    for _ in range(dt_c - 1):                                # open-loop slots
        x = x @ p.a.T + (p.k @ xbar) @ p.b.T + rng.standard_normal((n, 6)) @ lw.T
        xbar = p.a_cl @ xbar
    if mode == "CL":                                         # slot t: fresh estimate
        xh = x + rng.standard_normal((n, 6)) @ le.T
        x = x @ p.a.T + xh @ p.k.T @ p.b.T + rng.standard_normal((n, 6)) @ lw.T
    else:
        x = x @ p.a.T + (p.k @ xbar) @ p.b.T + rng.standard_normal((n, 6)) @ lw.T
    emp = x[:, :2].T @ x[:, :2] / n
    qc, qo = eq29(p, r_eta, xhat0, dt_c)
    theory = (qc if mode == "CL" else qo)[:2, :2]
    # statistical tolerance: ~4 standard errors of a second moment estimate
    se = np.sqrt((theory**2 + np.outer(np.diag(theory), np.diag(theory))) / n)
    assert np.all(np.abs(emp - theory) < 4 * se + 1e-9), (emp, theory)

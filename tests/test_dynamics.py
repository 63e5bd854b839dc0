"""UAV_A dynamics (eq. 11, 56-68) and the LQR gain."""
import control
import numpy as np
import pytest

from scc.models.dynamics import (Plant, command, continuous_model, discretise, lqr_gain,
                          process_noise_cov, step_truth, zoh_discretisation, zoh_position_gain)

RHO, DT = 0.01, 1.0


def closed_form(rho, dt):
    """Eq. (59)-(65) with the factor 1/2 of MODEL_NOTES pitfall 1, x-axis only (q, v, a)."""
    e = np.exp(-dt / rho)
    a = np.array([[1, dt, rho**2 * e + rho * dt - rho**2],
                  [0, 1, rho * (1 - e)],
                  [0, 0, e]])
    b = np.array([dt**2 / 2 - rho * dt + rho**2 * (1 - e), dt + rho * (e - 1), 1 - e])
    return a, b


@pytest.mark.parametrize("rho,dt", [(0.01, 1.0), (0.3, 1.0), (0.5, 0.2)])
def test_zoh_matches_corrected_closed_form(rho, dt):
    a, b = discretise(rho, dt)
    ca, cb = closed_form(rho, dt)
    for axis in (0, 1):
        idx = [axis, axis + 2, axis + 4]
        np.testing.assert_allclose(a[np.ix_(idx, idx)], ca, atol=1e-12)
        np.testing.assert_allclose(b[idx, axis], cb, atol=1e-12)
        np.testing.assert_allclose(b[idx, 1 - axis], 0, atol=1e-15)
    assert b[0, 0] == pytest.approx(zoh_position_gain(rho, dt), abs=1e-12)


@pytest.mark.parametrize("rho", [0.01, 0.3, 2.5])
@pytest.mark.parametrize("dt", [1e-4, 0.0125, 0.02, 0.1, 1.0, 5.0])
def test_closed_form_zoh_equals_python_control_c2d(rho, dt):
    """The vehicles' closed-form ZOH against python-control's c2d (expm of the augmented
    matrix): equal to rounding for short sub-steps and whole slots alike; no coupling of the
    two axes."""
    a, b = zoh_discretisation(rho, dt)
    ca, cb = discretise(rho, dt)
    np.testing.assert_allclose(a, ca, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b, cb, rtol=0, atol=1e-12)
    x_axis, y_axis = [0, 2, 4], [1, 3, 5]
    assert not a[np.ix_(x_axis, y_axis)].any() and not b[x_axis, 1].any() and not b[y_axis, 0].any()


def test_closed_form_zoh_keeps_its_digits_for_tiny_steps():
    """B's position entry dt^2/2 - rho dt + rho^2 (1 - e) cancels for dt << rho; with 1 - e
    from expm1 it keeps its relative accuracy (1 - exp(..) would lose ~8 digits here)."""
    rho, dt = 2.5, 1e-5
    _, b = zoh_discretisation(rho, dt)
    series = dt**3 / (6 * rho) - dt**4 / (24 * rho**2)      # Taylor series of the same entry
    assert b[0, 0] == pytest.approx(series, rel=1e-6)


def test_printed_eq59_is_wrong_by_the_half():
    rho, dt = 0.3, 1.0
    printed = rho**2 * (1 - np.exp(-dt / rho)) + dt * (dt - rho)
    a, b = discretise(rho, dt)
    assert abs(b[0, 0] - printed) > 0.4
    assert b[0, 0] == pytest.approx(printed - dt**2 / 2, abs=1e-12)


def test_process_noise_eq66_68():
    q = process_noise_cov(2.0, 0.25, 0.09)
    assert q[0, 0] == pytest.approx(8 * 0.25 / 3)
    assert q[0, 2] == q[2, 0] == pytest.approx(4 * 0.25 / 2)
    assert q[2, 2] == pytest.approx(2 * 0.25)
    assert q[1, 1] == pytest.approx(8 * 0.09 / 3)
    assert q[3, 3] == pytest.approx(2 * 0.09)
    assert q[4, 4] == 0.25 and q[5, 5] == 0.09
    assert q[0, 1] == 0 and q[0, 4] == 0
    assert np.all(np.linalg.eigvalsh(q) > 0)


def test_lqr_sign_convention_and_stability():
    a, b = discretise(RHO, DT)
    k = lqr_gain(a, b, [1] * 6, [1] * 2)
    k_ctrl, _, _ = control.dlqr(a, b, np.eye(6), np.eye(2))
    np.testing.assert_allclose(k, -np.asarray(k_ctrl))
    assert np.max(np.abs(np.linalg.eigvals(a + b @ k))) < 1
    assert k[0, 0] < 0  # pushing back towards the HP: u = K x opposes a positive deviation


def test_continuous_model_y_axis_is_y():
    ac, bc = continuous_model(RHO)
    assert ac[5, 5] == -1 / RHO and bc[5, 1] == 1 / RHO and bc[5, 0] == 0


def test_step_truth_and_command():
    p = Plant.build(RHO, DT, 0.25, 0.25, [1] * 6, [1] * 2, 5.0)
    rng = np.random.default_rng(3)
    x, u, z = rng.normal(size=6), np.array([0.3, -0.2]), rng.normal(size=6)
    out = np.empty(6)
    step_truth(p.a, p.b, p.q_w_chol, x, u, z, out)
    np.testing.assert_allclose(out, p.a @ x + p.b @ u + p.q_w_chol @ z, atol=1e-12)
    u_out = np.empty(2)
    command(p.k, np.array([100.0, -1, 0, 0, 0, 0]), 5.0, u_out)
    assert u_out[0] == -5.0                       # clipped to the vehicle limit
    command(p.k, np.array([1.0, 0.5, 0.1, 0, 0, 0]), 5.0, u_out)
    expect = p.k @ np.array([1.0, 0.5, 0.1, 0, 0, 0])
    np.testing.assert_array_equal(u_out, expect.astype(np.float32).astype(float))


def test_plant_cache_equals_python_control(tmp_path, monkeypatch):
    """A, B, K from the disk cache are python-control's (eq. 11 by exact ZOH, dlqr), for both
    discretisations; a second build reads the file instead of computing."""
    import scc.models.dynamics as dyn
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    for disc in ("exact", "paper"):
        a, b, k = dyn.discretised_plant(0.01, 1.0, [1] * 6, [1, 1], disc)
        assert dyn.plant_cache_path(0.01, 1.0, [1] * 6, [1, 1], disc).exists()
        a0, b0 = dyn.DISCRETISATIONS[disc](0.01, 1.0)
        k0, _, _ = control.dlqr(a0, b0, np.eye(6), np.eye(2))
        np.testing.assert_array_equal(a, a0)
        np.testing.assert_array_equal(b, b0)
        np.testing.assert_array_equal(k, -np.asarray(k0))
    monkeypatch.setattr(dyn, "lqr_gain", lambda *a: pytest.fail("cache miss"))
    a1, _, k1 = dyn.discretised_plant(0.01, 1.0, [1] * 6, [1, 1], "paper")
    np.testing.assert_array_equal(k1, k)
    other = dyn.plant_cache_path(0.01, 2.0, [1] * 6, [1, 1], "paper")
    assert not other.exists()                      # the key includes the inputs


def test_sil_processes_do_not_import_matplotlib():
    """With a warm plant cache, the SIL processes' modules and a World of configs/paper.yaml
    load neither python-control nor matplotlib, nor scipy.stats and scipy.integrate (a second
    of every SIL process's start between them)."""
    import subprocess
    import sys

    from tests.conftest import CONFIGS, ROOT
    build = (f"from scc.config import load_scenario; from scc.world import World; "
             f"World.build(load_scenario({str(CONFIGS / 'paper.yaml')!r}))")
    subprocess.run([sys.executable, "-c", build], check=True, cwd=ROOT)        # warm the cache
    probe = ("import sys; import cc.service, uav_sim.vehicle, link_emulator.emulator, "
             f"ue_sim.evaluator; {build}; "
             "print(sorted(m for m in ('matplotlib', 'control', 'scipy.stats', 'scipy.integrate') "
             "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], check=True, cwd=ROOT,
                         capture_output=True, text=True).stdout
    assert out.strip() == "[]", out

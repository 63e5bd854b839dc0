"""The CC's slot kernels (CcCore.plan / CcCore.close) against hand-derived values on hand-built
states, the channel's gain distribution and path loss, rates with a slot that is not 1 s, which
slots a blocking window blocks, and the sensing success the allocation delivers."""
import itertools
import subprocess
import sys

import numpy as np
import pytest
from scipy import optimize, stats

from scc import engine
from scc.models.blocklength import blocklength, success_probability
from scc.cc_core import CcCore
from scc.config import load_scenario
from scc.models.positioning import projected_variance
from scc.link_faults import SensingFaults
from scc.world import World
from tests.conftest import CONFIGS, ROOT

P_REQ = 0.95                     # configs/paper.yaml scheme.success_rate


def _hand_state(w: World, rng: np.random.Generator):
    """A CC state a few slots after a sensing: x_bar small and random, E = R_eta propagated k
    open-loop slots (k = 2j: some UAV_A need sensing, some not), so every UAV_A has its own second moments."""
    p = w.plant
    xbar = rng.normal(0.0, [0.5, 0.5, 0.2, 0.2, 0.05, 0.05], (w.n_uav, 6))
    e = np.empty((w.n_uav, 6, 6))
    for j in range(w.n_uav):
        ej = w.r_eta[j]
        for _ in range(2 * j):
            ej = p.a @ ej @ p.a.T + p.q_w
        e[j] = ej
    return xbar, e


def _core_with_state(w, xbar, e, scheme="proposed"):
    core = CcCore(w, scheme)
    core.state.xbar[:] = xbar
    core.state.e[:] = e
    return core


def test_plan_matches_hand_computed_moments_allocation_and_expected_mse(paper, paper_world):
    """cc_plan: gamma (eq. 69), Q^(c|o) (eq. 29-30 as m m^T + A E A^T + Q_w etc.), kappa
    (eq. 50) and phi (eq. 51), theta of eq. (72) at P_req^(1/3) per link, P^(c) = product of
    the three links' P^(s) (eq. 37, 70) = P_req, and each UE's E{MSE} (eq. 38) summed here
    over its 2^3 sensing events (eq. 39), not by the model's event_sum."""
    w, p = paper_world, paper_world.plant
    xbar, e = _hand_state(w, np.random.default_rng(5))
    gains = np.linspace(0.4, 2.5, w.n_beacon)           # unequal: each link its own SNR
    core = _core_with_state(w, xbar, e)
    pl = core.plan(0, gains)
    np.testing.assert_allclose(pl.gamma, w.mean_snr * gains, rtol=1e-15)
    lam2 = paper.scheme.scaling_factor ** 2
    q_inv = stats.norm.isf(1.0 - P_REQ ** (1.0 / 3.0))
    for j in range(w.n_uav):
        m = p.a_cl @ xbar[j]
        qo = (np.outer(m, m) + p.a @ e[j] @ p.a.T + p.q_w)[:2, :2]
        qc = (np.outer(m, m) + p.a_cl @ e[j] @ p.a_cl.T + w.f_cl[j] + p.q_w)[:2, :2]
        np.testing.assert_allclose(pl.qo[j], qo, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(pl.qc[j], qc, rtol=1e-10, atol=1e-12)
        n = w.served_count[j]
        kap = max((h @ qo @ h - lam2 * s2 for h, s2 in
                   zip(w.served_h[j, :n], w.served_sigma2[j, :n])), default=-np.inf)
        assert pl.kappa[j] == pytest.approx(kap, rel=1e-10, abs=1e-12)
        assert pl.phi[j] == (kap >= 0)
        if pl.phi[j]:
            gam = w.mean_snr[w.triples[j]] * gains[w.triples[j]]
            theta = [blocklength(q_inv, g, 256.0) for g in gam]
            assert max(theta) < 2000                      # no cap: exact targets
            np.testing.assert_allclose(pl.theta[j], theta, rtol=1e-12)
            np.testing.assert_allclose(pl.ps[j], P_REQ ** (1 / 3), rtol=1e-9)
            assert pl.p_cl[j] == pytest.approx(P_REQ, rel=1e-9)
            assert pl.p_cl[j] == pytest.approx(np.prod([success_probability(t, g, 256.0)
                                                        for t, g in zip(theta, gam)]), rel=1e-12)
        else:
            assert pl.p_cl[j] == 0.0 and not pl.theta[j].any()
    assert pl.phi.any() and not pl.phi.all(), "the hand state should schedule some UAV_A"
    for m in range(w.n_ue):
        serv = w.serving[m]
        dc = [projected_variance(w.ue_h[m, i], pl.qc[j]) for i, j in enumerate(serv)]
        do = [projected_variance(w.ue_h[m, i], pl.qo[j]) for i, j in enumerate(serv)]
        weight = (w.ue_s[m] ** 2).sum(axis=0)           # |S_:,i|^2 (eq. 36)
        want = 0.0                                       # eq. (37-39), every event by hand
        for event in itertools.product((True, False), repeat=len(serv)):
            prob = np.prod([pl.p_cl[j] if cl else 1.0 - pl.p_cl[j]
                            for j, cl in zip(serv, event)])
            mse = w.ue_base[m] + sum(weight[i] * (dc[i] if cl else do[i])
                                     for i, cl in enumerate(event))
            want += prob * mse
        assert pl.exp_mse[m] == pytest.approx(want, rel=1e-12)


def test_plan_per_link_targets_with_a_capped_link(paper_world):
    """A link in a deep fade sends with the cap and its P^(s) is eq. (70) at the cap; P^(c) is
    still the product of all three links (not one link's)."""
    w = paper_world
    xbar, e = _hand_state(w, np.random.default_rng(6))
    core = _core_with_state(w, xbar, e, "continuous")
    gains = np.ones(w.n_beacon)
    j = 0
    deep = w.triples[j, 1]
    q_inv = stats.norm.isf(1.0 - P_REQ ** (1.0 / 3.0))
    # a fade where the target needs 2,300 symbols: the cap (2,000) gives a P^(s) well above 0
    fade = optimize.brentq(lambda x: blocklength(q_inv, w.mean_snr[deep] * x, 256.0) - 2300.0,
                           1e-6, 1.0)
    gains[deep] = fade
    pl = core.plan(0, gains)
    assert pl.cap_hit[j, 1] and pl.theta[j, 1] == 2000.0
    ps_cap = success_probability(2000.0, w.mean_snr[deep] * fade, 256.0)
    assert pl.ps[j, 1] == pytest.approx(ps_cap, rel=1e-12) and 0.3 < ps_cap < P_REQ ** (1 / 3)
    assert pl.p_cl[j] == pytest.approx(ps_cap * P_REQ ** (2 / 3), rel=1e-9)


def test_close_advances_every_uav_with_its_own_r_eta(paper_world):
    """cc_close: a UAV_A sensed with exact ranges restarts at its ML estimate with E = its own
    R_eta,j (eq. 10), then x_bar <- A^c x^, E <- A R_eta,j A^T + Q_w (eq. 13, 15) and u = K x^;
    one not sensed propagates its prediction."""
    w, p = paper_world, paper_world.plant
    assert not np.allclose(w.r_eta[0], w.r_eta[1])       # precondition: the R_eta differ
    rng = np.random.default_rng(8)
    xbar, e = _hand_state(w, rng)
    core = _core_with_state(w, xbar, e, "continuous")
    core.plan(0, np.ones(w.n_beacon))
    truth = xbar + rng.normal(0, 0.3, xbar.shape)
    success = np.arange(w.n_uav) % 2 == 0
    ranges = np.zeros((w.n_uav, 3))
    kin = truth[:, 2:6].copy()
    for j in range(w.n_uav):
        q = w.hps[j] + truth[j, :2]
        ranges[j] = np.linalg.norm(w.beacons[w.triples[j]] - q, axis=1)
    cl = core.close(success, ranges, kin)
    for j in range(w.n_uav):
        if success[j]:
            np.testing.assert_allclose(cl.xhat[j], truth[j], atol=1e-6)
            np.testing.assert_allclose(cl.u[j], p.k @ cl.xhat[j], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(core.state.xbar[j], p.a_cl @ cl.xhat[j], atol=1e-9)
            np.testing.assert_allclose(core.state.e[j], p.a @ w.r_eta[j] @ p.a.T + p.q_w,
                                       rtol=1e-12, atol=1e-15)
        else:
            np.testing.assert_allclose(cl.u[j], p.k @ xbar[j], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(core.state.xbar[j], p.a_cl @ xbar[j], atol=1e-12)
            np.testing.assert_allclose(core.state.e[j], p.a @ e[j] @ p.a.T + p.q_w,
                                       rtol=1e-12, atol=1e-15)
    assert core.tally.successes.tolist() == success.astype(int).tolist()


def test_fading_is_exp1_power_ks(paper, paper_world):
    """|h|^2 ~ Exp(1) (Rayleigh power, MODEL_NOTES): the engine's SNRs over the mean SNR pass a
    KS test against Exp(1) and fail it against the Rayleigh amplitude's law."""
    res = engine.run(paper, slots=3000, scheme="none", traces=True, world=paper_world)
    g = (res.traces["gamma"] / paper_world.mean_snr).ravel()
    assert stats.kstest(g, "expon").pvalue > 1e-3
    assert stats.kstest(g, "rayleigh", args=(0, np.sqrt(0.5))).pvalue < 1e-6
    assert g.mean() == pytest.approx(1.0, abs=0.03)


def test_path_loss_exponent_is_the_configured_one():
    """mean SNR (P_t/N_0) beta_0 d^-alpha with alpha = 3: 137 dB - 60 dB - 90 dB = -13 dB."""
    sc = load_scenario(CONFIGS / "paper.yaml", ["radio.path_loss_exponent=3"])
    w = World.build(sc)
    d = np.linalg.norm(w.bss - w.beacons, axis=1)
    np.testing.assert_allclose(d, 1000.0)
    np.testing.assert_allclose(w.mean_snr, 10 ** 13.7 * 1e-6 * 1000.0 ** -3, rtol=1e-12)


def test_rates_are_per_second_with_half_second_slots():
    """dynamics.slot_s = 0.5: scheduling and symbol rates divide by slots x 0.5 s."""
    sc = load_scenario(CONFIGS / "paper.yaml", ["dynamics.slot_s=0.5"])
    slots = 400
    res = engine.run(sc, slots=slots, scheme="proposed", traces=True)
    m, tr = res.metrics, res.traces
    n_uav = tr["phi"].shape[1]
    assert tr["phi"].sum() > 0
    assert m["scheduling_rate"] == pytest.approx(tr["phi"].sum() / (n_uav * slots * 0.5))
    assert m["symbols_rate"] == pytest.approx(tr["symbols"].sum() / (n_uav * slots * 0.5))


@pytest.mark.parametrize("slot_s, windows", [
    (1.0, {3: range(62, 72), 5: range(97, 103), 6: range(19, 24)}),
    (0.5, {3: range(125, 144), 5: range(195, 206), 6: range(39, 48)}),
])
def test_blocking_windows_block_exactly_these_slots(slot_s, windows):
    """Slot t ends at (t+1) slot_s; a window [from, to] blocks the slots whose end lies in it:
    UAV_A 4 at 63-72 s, 6 at 98-103 s, 7 at 20-24 s (configs/link_blocking.yaml)."""
    sc = load_scenario(CONFIGS / "link_blocking.yaml", [f"dynamics.slot_s={slot_s}"])
    faults = SensingFaults(World.build(sc))
    n = int(round(130 / slot_s))
    mask = faults.blocked(0, n)
    for j in range(mask.shape[1]):
        assert np.flatnonzero(mask[:, j]).tolist() == list(windows.get(j, [])), j
    np.testing.assert_array_equal(faults.blocked(50, 30), mask[50:80])      # any chunk start
    keep = faults.keep(0, n)
    assert (keep[mask] == 0).all() and (keep[~mask] == 1.0).all()


def test_sensing_success_meets_p_req_up_to_cap_effects(paper, paper_world):
    """A scheduled UAV_A's three links deliver together with P^(c) = P_req unless a cap
    binds: over a run the success rate is at least P_req (1 - capped fraction) - 4 sigma."""
    m = engine.run(paper, slots=20_000, scheme="proposed", world=paper_world).metrics
    n = m["schedules"]
    capped = m["blocklength_cap_hits"] / n
    sigma = np.sqrt(P_REQ * (1 - P_REQ) / n)
    assert m["sensing_success_rate"] >= P_REQ * (1 - capped) - 4 * sigma
    assert m["sensing_success_rate"] <= P_REQ + 4 * sigma


@pytest.mark.parametrize("args", [("sim", "configs/paper.yaml", "--slots", "0"),
                                  ("sim", "configs/paper.yaml", "--slots", "-3"),
                                  ("reproduce", "--sweep-slots", "0")])
def test_non_positive_slots_exit_2_with_one_line(args):
    r = subprocess.run([sys.executable, "-m", "scc.cli", *args], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and args[-2] in lines[0], r.stderr

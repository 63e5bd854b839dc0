"""One slot of the system, split by who does what (Fig. 2). Each function is compiled once and
called both by the batch engine's loop and by the SIL processes, so both compute every number
with the same code:

* :func:`cc_plan`        control centre: predict (eq. 29-30), schedule (eq. 50-51), allocate
                         (eq. 52, 70-72), expected MSE of every UE (eq. 37-39);
* :func:`link_delivery`  link emulator: each sensing link delivers with P^(s) (eq. 70);
* :func:`vehicle_sense`  UAV_A: TWR ranges and onboard sensors (eq. 2, 8);
* :func:`cc_close`       control centre: ML estimate (eq. 4-9), LQR command (eq. 12-14) and the
                         prediction bookkeeping (eq. 13, 15);
* :func:`ue_errors`      UEs: TWR ranging to the true UAV_A positions and ILS (eq. 16-23).
"""
from __future__ import annotations

import numba
import numpy as np

from .blocklength import allocate, success_probability
from .channel import snr
from .dynamics import command
from .positioning import event_sum, projected_variance, range_report, serving_weight
from .scheduling import NONE, kappa, scheduled
from .sensing import estimate_state_at, ils_solve_many, measure_kinematics, measure_ranges
from .stability import predicted_position_moments, propagate, restart

# The slot functions are compiled on their own (the SIL calls them one slot at a time) and are
# called by the batch engine's compiled loop; every helper below them is inlined. Those that
# allocate nothing (_SLOT) are inlined into the engine's loop too. cc_plan and ue_errors need
# small scratch arrays and are plain calls (_CALLED): an allocation can raise, and code that can
# raise inside the loop would stop numba from pruning the reference counting of the array views
# around it. (cc_plan could not be inlined anyway: numba cannot inline a call with more than 30
# arguments.) The same holds for if/else branches that pass different arrays to the same
# inlined helper, and for tuples indexed at run time, so the helpers avoid both.
_SLOT = dict(cache=True, inline="always", error_model="numpy")
_CALLED = dict(cache=True, error_model="numpy")


@numba.njit(**_SLOT)
def _allocate_links(j, triples, mean_snr, fading_gain, q_inv, data_bits, cap, theta, ps, cap_hit):
    """Blocklength (eq. 52, 72) and success probability (eq. 70) of the 3 links of scheduled UAV_A
    j; returns P^(c)_j, the probability that all three deliver (eq. 37)."""
    p = 1.0
    for k in range(3):
        gamma = snr(mean_snr[triples[j, k]], fading_gain[triples[j, k]])
        th, hit = allocate(q_inv, gamma, data_bits, cap)
        theta[j, k] = th
        cap_hit[j, k] = hit
        ps[j, k] = success_probability(th, gamma, data_bits)
        p *= ps[j, k]
    return p


@numba.njit(**_SLOT)
def _ue_expected_mse(m, serving, ue_h, ue_s, ue_base, qc, qo, p_cl, c):
    """E{MSE_m,t+1} of UE m (eq. 35-39) from its serving UAV_A's Q^(c|o) and P^(c);
    `c` is (3, N_A^U) scratch for the per-UAV_A terms."""
    for i in range(serving.shape[1]):
        j = serving[m, i]
        w = serving_weight(ue_s[m], i)
        c[0, i] = w * projected_variance(ue_h[m, i], qc[j])
        c[1, i] = w * projected_variance(ue_h[m, i], qo[j])
        c[2, i] = p_cl[j]
    return event_sum(ue_base[m], c[0], c[1], c[2])


@numba.njit(**_CALLED)
def cc_plan(scheme, slot, interval, lam2, a, a_pred, q_w, f_cl, xbar, e,
            served_h, served_sigma2, served_count, triples, mean_snr, fading_gain,
            q_inv, data_bits, cap, serving, ue_h, ue_s, ue_base,
            phi, theta, ps, cap_hit, kap, qc, qo, p_cl, exp_mse):
    """The CC's decisions for slot `slot` given the channel gains |h_i,t|^2 it estimated."""
    for j in range(xbar.shape[0]):
        predicted_position_moments(a, a_pred, f_cl[j], q_w, xbar[j], e[j], qc[j], qo[j])
        n = served_count[j]
        kap[j] = kappa(served_h[j, :n], served_sigma2[j, :n], lam2, qo[j])
        phi[j] = scheduled(scheme, kap[j], slot, interval)
        for k in range(3):
            theta[j, k] = 0.0
            ps[j, k] = 0.0
            cap_hit[j, k] = False
        p_cl[j] = 0.0
        if phi[j]:
            p_cl[j] = _allocate_links(j, triples, mean_snr, fading_gain, q_inv, data_bits, cap,
                                      theta, ps, cap_hit)
    c = np.empty((3, serving.shape[1]))
    for m in range(serving.shape[0]):
        exp_mse[m] = _ue_expected_mse(m, serving, ue_h, ue_s, ue_base, qc, qo, p_cl, c)


@numba.njit(**_SLOT)
def link_delivery(ps, uniforms, blocked, forced_loss, out):
    """Sensing link k delivers iff u_k < P^(s)_k (1 - forced loss) and the link is not blocked."""
    for k in range(ps.shape[0]):
        out[k] = (not blocked) and uniforms[k] < ps[k] * (1.0 - forced_loss)


@numba.njit(**_SLOT)
def vehicle_sense(x, hp, beacons3, sigma_d, sigma_v, sigma_a, z, ranges, kin):
    """The sensing report of one UAV_A at its true state x (eq. 2, 8), float32-rounded."""
    q = (hp[0] + x[0], hp[1] + x[1])
    measure_ranges(q, beacons3, sigma_d, z[:3], ranges)
    measure_kinematics(x, sigma_v, sigma_a, z[3:7], kin)


@numba.njit(**_SLOT)
def _command(scheme, k_gain, x, limit, out):
    """u = K x (eq. 14) from the estimate or prediction x; zero for the system without control.

    (No if/else around the inlined call: see the note on array reference counting above.)
    """
    command(k_gain, x, limit, out)
    if scheme == NONE:
        out[0] = 0.0
        out[1] = 0.0


@numba.njit(**_SLOT)
def cc_close(scheme, success, ranges, kin, beacons, triples, hps, tol, max_iter, k_gain, limit,
             a, a_pred, q_w, r_eta, xbar, e, xhat, u):
    """Estimate (CL) or predict (OL), command u = K x (eq. 14), then advance (eq. 13, 15).

    This is :func:`scc.stability.advance` with the command issued between its two steps: after
    a success the prediction restarts from the estimate, so x_bar is the state the command uses.
    """
    for j in range(xbar.shape[0]):
        if success[j]:
            estimate_state_at(ranges[j], kin[j], beacons, triples[j], hps[j], tol, max_iter,
                              xhat[j])
            restart(xhat[j], r_eta[j], xbar[j], e[j])
        _command(scheme, k_gain, xbar[j], limit, u[j])
        propagate(a, a_pred, q_w, xbar[j], e[j])


@numba.njit(**_CALLED)
def ue_errors(x, hps, ues, serving, guess, h_v, sigma_r, z, tol, max_iter, err):
    """Realised ILS errors ||p^_m - p_m|| of every UE (eq. 16-23) at true UAV_A states x."""
    m_ue, n_s = serving.shape
    r = np.empty((m_ue, n_s))
    fix = np.empty((m_ue, 2))
    iterations = np.empty(m_ue, np.int64)
    going = np.empty(m_ue, np.bool_)
    for m in range(ues.shape[0]):
        for i in range(serving.shape[1]):
            j = serving[m, i]
            r[m, i] = range_report(ues[m, 0], ues[m, 1], hps[j, 0] + x[j, 0],
                                   hps[j, 1] + x[j, 1], h_v, sigma_r, z[m, i])
    ils_solve_many(r, hps, serving, h_v, guess, tol, max_iter, fix, iterations, going)
    for m in range(ues.shape[0]):
        dx = fix[m, 0] - ues[m, 0]
        dy = fix[m, 1] - ues[m, 1]
        err[m] = np.sqrt(dx * dx + dy * dy)

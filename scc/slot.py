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
from .positioning import expected_mse, projected_variance, ranging
from .scheduling import NONE, kappa, scheduled
from .sensing import estimate_state, ils_fix, measure_kinematics, measure_ranges
from .stability import advance, predicted_position_moments


@numba.njit(cache=True)
def cc_plan(scheme, slot, interval, lam2, a, a_pred, q_w, f_cl, xbar, e,
            served_h, served_sigma2, served_count, triples, mean_snr, fading_gain,
            q_inv, data_bits, cap, serving, ue_h, ue_s, ue_base,
            phi, theta, ps, cap_hit, kap, qc, qo, p_cl, exp_mse):
    """The CC's decisions for slot `slot` given the channel gains |h_i,t|^2 it estimated."""
    n_a = xbar.shape[0]
    for j in range(n_a):
        predicted_position_moments(a, a_pred, f_cl[j], q_w, xbar[j], e[j], qc[j], qo[j])
        n = served_count[j]
        kap[j] = kappa(served_h[j, :n], served_sigma2[j, :n], lam2, qo[j])
        phi[j] = scheduled(scheme, kap[j], slot, interval)
        p_cl[j] = 1.0 if phi[j] else 0.0
        for k in range(3):
            theta[j, k] = 0.0
            ps[j, k] = 0.0
            cap_hit[j, k] = False
            if phi[j]:
                gamma = snr(mean_snr[triples[j, k]], fading_gain[triples[j, k]])
                th, hit = allocate(q_inv, gamma, data_bits, cap)
                theta[j, k] = th
                cap_hit[j, k] = hit
                ps[j, k] = success_probability(th, gamma, data_bits)
                p_cl[j] *= ps[j, k]
    n_s = serving.shape[1]
    d_cl = np.empty(n_s)
    d_ol = np.empty(n_s)
    pc = np.empty(n_s)
    for m in range(serving.shape[0]):
        for i in range(n_s):
            j = serving[m, i]
            d_cl[i] = projected_variance(ue_h[m, i], qc[j])
            d_ol[i] = projected_variance(ue_h[m, i], qo[j])
            pc[i] = p_cl[j]
        exp_mse[m] = expected_mse(ue_s[m], ue_base[m], d_cl, d_ol, pc)


@numba.njit(cache=True)
def link_delivery(ps, uniforms, blocked, forced_loss, out):
    """Sensing link k delivers iff u_k < P^(s)_k (1 - forced loss) and the link is not blocked."""
    for k in range(ps.shape[0]):
        out[k] = (not blocked) and uniforms[k] < ps[k] * (1.0 - forced_loss)


@numba.njit(cache=True)
def vehicle_sense(x, hp, beacons3, sigma_d, sigma_v, sigma_a, z, ranges, kin):
    """The sensing report of one UAV_A at its true state x (eq. 2, 8), float32-rounded."""
    q = np.empty(2)
    q[0] = hp[0] + x[0]
    q[1] = hp[1] + x[1]
    measure_ranges(q, beacons3, sigma_d, z[:3], ranges)
    measure_kinematics(x, sigma_v, sigma_a, z[3:7], kin)


@numba.njit(cache=True)
def cc_close(scheme, success, ranges, kin, beacons, triples, hps, tol, max_iter, k_gain, limit,
             a, a_pred, q_w, r_eta, xbar, e, xhat, u):
    """Estimate (CL) or predict (OL), command u = K x (eq. 14), then advance (eq. 13, 15)."""
    scratch = np.empty((3, 6, 6))
    for j in range(xbar.shape[0]):
        if success[j]:
            estimate_state(ranges[j], kin[j], beacons[triples[j]], hps[j], tol, max_iter, xhat[j])
            src = xhat[j]
        else:
            src = xbar[j]
        if scheme == NONE:
            u[j, 0] = 0.0
            u[j, 1] = 0.0
        else:
            command(k_gain, src, limit, u[j])
        advance(a, a_pred, q_w, r_eta[j], success[j], xhat[j], xbar[j], e[j], scratch)


@numba.njit(cache=True)
def ue_errors(x, hps, ues, serving, guess, h_v, sigma_r, z, tol, max_iter, err):
    """Realised ILS errors ||p^_m - p_m|| of every UE (eq. 16-23) at true UAV_A states x."""
    n_s = serving.shape[1]
    q_true = np.empty((n_s, 2))
    anchors = np.empty((n_s, 2))
    r = np.empty(n_s)
    p_hat = np.empty(2)
    for m in range(ues.shape[0]):
        for i in range(n_s):
            j = serving[m, i]
            q_true[i, 0] = hps[j, 0] + x[j, 0]
            q_true[i, 1] = hps[j, 1] + x[j, 1]
            anchors[i, 0] = hps[j, 0]
            anchors[i, 1] = hps[j, 1]
        ranging(ues[m], q_true, h_v, sigma_r, z[m], r)
        ils_fix(r, anchors, h_v, guess[m], tol, max_iter, p_hat)
        dx = p_hat[0] - ues[m, 0]
        dy = p_hat[1] - ues[m, 1]
        err[m] = np.sqrt(dx * dx + dy * dy)

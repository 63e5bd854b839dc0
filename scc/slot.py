"""One slot of the system, split by who does what (Fig. 2). Each function is compiled once and
called both by the batch engine's loop and by the SIL processes (through
:class:`scc.cc_core.CcCore` for the CC), so both compute every number with the same code:

* :func:`cc_plan`        control centre: predict (eq. 29-30), kappa (eq. 50), the scheme's
                         schedule and allocation (eq. 51-52, 70-72, :mod:`scc.schemes`), expected
                         MSE of every UE (eq. 37-39);
* :func:`link_delivery`  link emulator: each sensing link delivers with P^(s) (eq. 70);
* :func:`vehicle_sense`  UAV_A: TWR ranges and onboard sensors (eq. 2, 8);
* :func:`cc_close`       control centre: ML estimate (eq. 4-9), LQR command (eq. 12-14) and the
                         prediction bookkeeping (eq. 13, 15);
* :func:`ue_errors`      UEs: TWR ranging to the true UAV_A positions and ILS (eq. 16-23);
* :func:`position_errors` the referee: each UAV_A's true distance from its HP.

They take the typed records of :mod:`scc.records`.
"""
from __future__ import annotations

import numba
import numpy as np

from .models.channel import snr
from .models.dynamics import command
from .models.positioning import event_sum, projected_variance, range_report, serving_weight
from .models.scheduling import kappa
from .schemes.dispatch import plan_scheme
from .models.sensing import estimate_state_at, ils_solve_many, measure_kinematics, measure_ranges
from .models.stability import predicted_position_moments, propagate, restart

# The slot functions are compiled on their own (the SIL calls them one slot at a time) and are
# called by the batch engine's compiled loop. Those marked _SLOT are inlined into it; cc_plan and
# ue_errors are plain calls (one per slot). None of them allocates (scratch space is part of the
# records) or calls anything that can raise: code that can raise inside the loop stops numba from
# pruning the reference counting of the arrays around it. Every array a function takes is
# reference-counted, and numba prunes those counts only in simple code, so each function takes
# its arrays out of the records once, at its top, and the inlined helpers in its loops take
# scalars or, when they are branch-free, arrays; if/else branches that pass different arrays to
# the same inlined helper and tuples indexed at run time are avoided for the same reason.
_SLOT = dict(cache=True, inline="always", error_model="numpy")
_CALLED = dict(cache=True, error_model="numpy")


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
def cc_plan(t, sp, cc, st, gains, pl):
    """The CC's decisions for slot t given the channel gains |h_i,t|^2 it estimated: the
    predicted moments of every UAV_A for t+1 (eq. 29-30) and kappa (eq. 50), then the scheme's
    schedule and allocation, then every UE's expected MSE for t+1 (eq. 37-39)."""
    a, a_pred, q_w, f_cl, mean_snr = cc.a, cc.a_pred, cc.q_w, cc.f_cl, cc.mean_snr
    served_h, served_sigma2, served_count = cc.served_h, cc.served_sigma2, cc.served_count
    xbar, e = st.xbar, st.e
    qc, qo, kap, gamma = pl.qc, pl.qo, pl.kappa, pl.gamma
    for i in range(gains.shape[0]):
        gamma[i] = snr(mean_snr[i], gains[i])
    for j in range(xbar.shape[0]):
        predicted_position_moments(a, a_pred, f_cl[j], q_w, xbar[j], e[j], qc[j], qo[j])
        n = served_count[j]
        kap[j] = kappa(served_h[j, :n], served_sigma2[j, :n], sp.lam2, qo[j])
    plan_scheme(t, sp, cc, st, pl)
    serving, ue_h, ue_s, ue_base = cc.serving, cc.ue_h, cc.ue_s, cc.ue_base
    p_cl, exp_mse, work = pl.p_cl, pl.exp_mse, pl.work
    for m in range(exp_mse.shape[0]):
        exp_mse[m] = _ue_expected_mse(m, serving, ue_h, ue_s, ue_base, qc, qo, p_cl, work)


@numba.njit(**_SLOT)
def link_delivery(ps, uniforms, keep, out):
    """Sensing link k delivers iff u_k < P^(s)_k keep_k (eq. 70; keep_k: the scenario's faults
    and link events on the link, 0 when it is blocked, see :mod:`scc.link_faults`)."""
    for k in range(ps.shape[0]):
        out[k] = uniforms[k] < ps[k] * keep[k]


@numba.njit(**_SLOT)
def vehicle_sense(x, hp, beacons3, sigma_d, sigma_v, sigma_a, z, ranges, kin):
    """The sensing report of one UAV_A at its true state x (eq. 2, 8), float32-rounded."""
    q = (hp[0] + x[0], hp[1] + x[1])
    measure_ranges(q, beacons3, sigma_d, z[:3], ranges)
    measure_kinematics(x, sigma_v, sigma_a, z[3:7], kin)


@numba.njit(**_SLOT)
def _command(k_gain, x, limit, controlled, out):
    """u = K x (eq. 14) from the estimate or prediction x; zero for the system without control.

    (No if/else around the inlined call: see the note on array reference counting above.)
    """
    command(k_gain, x, limit, out)
    if not controlled:
        out[0] = 0.0
        out[1] = 0.0


@numba.njit(**_SLOT)
def cc_close(cc, st, cl):
    """Estimate (CL) or predict (OL), command u = K x (eq. 14), then advance (eq. 13, 15).

    This is :func:`scc.models.stability.advance` with the command issued between its two steps: after
    a success the prediction restarts from the estimate, so x_bar is the state the command uses.
    Reads cl.success, cl.ranges, cl.kin; writes cl.xhat (of the UAV_A sensed) and cl.u.
    """
    a, a_pred, q_w, k_gain, r_eta = cc.a, cc.a_pred, cc.q_w, cc.k_gain, cc.r_eta
    beacons, triples, hps = cc.beacons, cc.triples, cc.hps
    xbar, e = st.xbar, st.e
    success, ranges, kin, xhat, u = cl.success, cl.ranges, cl.kin, cl.xhat, cl.u
    for j in range(xbar.shape[0]):
        if success[j]:
            estimate_state_at(ranges[j], kin[j], beacons, triples[j], hps[j], cc.ml_tol,
                              cc.ml_iter, xhat[j])
            restart(xhat[j], r_eta[j], xbar[j], e[j])
        _command(k_gain, xbar[j], cc.accel_limit, cc.controlled, u[j])
        propagate(a, a_pred, q_w, xbar[j], e[j])


@numba.njit(**_CALLED)
def position_errors(x, out):
    """||q_j - HP_j|| of every UAV_A from its true deviation state x[j] (eq. 11)."""
    for j in range(x.shape[0]):
        out[j] = np.sqrt(x[j, 0] * x[j, 0] + x[j, 1] * x[j, 1])


@numba.njit(**_CALLED)
def ue_errors(ue, x, z, err):
    """Realised ILS errors ||p^_m - p_m|| of every UE (eq. 16-23) at true UAV_A states x;
    z[m, i] is UE m's ranging noise (standard normal) to its i-th serving UAV_A."""
    hps, ues, serving = ue.hps, ue.ues, ue.serving
    r, fix, iterations, going = ue.ranges, ue.fix, ue.iterations, ue.going
    for m in range(ues.shape[0]):
        for i in range(serving.shape[1]):
            j = serving[m, i]
            r[m, i] = range_report(ues[m, 0], ues[m, 1], hps[j, 0] + x[j, 0],
                                   hps[j, 1] + x[j, 1], ue.h_v, ue.sigma_r, z[m, i])
    ils_solve_many(r, hps, serving, ue.h_v, ue.guess, ue.tol, ue.max_iter, fix, iterations, going)
    for m in range(ues.shape[0]):
        dx = fix[m, 0] - ues[m, 0]
        dy = fix[m, 1] - ues[m, 1]
        err[m] = np.sqrt(dx * dx + dy * dy)

"""Stability prediction (eq. 24-30) and the prediction bookkeeping of eq. (13), (15).

The CC keeps, per UAV_A, the prediction x_bar_t = (A^(c))^dt x^_{t-dt} (eq. 13) and the
covariance E_t of the prediction error e_t = x_t - x_bar_t. From eq. (25), e_t = C^(dt) eta +
sum_k A^k w with C^(dt) = -A^dt (the bracket of eq. 28 telescopes), so

    E_t = A^dt R_eta A^dt^T + sum_{k<dt} A^k Q_w A^k^T,   E_{t+1} = A E_t A^T + Q_w (open loop),

and after a successful sensing E = R_eta (dt = 0). The second moments of eq. (29) are then

    Q^(o)_{x,t+1} = m m^T + A E_t A^T + Q_w,
    Q^(c)_{x,t+1} = m m^T + A^(c) E_t A^(c)T + (BK) R_eta (BK)^T + Q_w,     m = A^(c) x_bar_t,

which tests check term by term against the sums of eq. (29). Note (MODEL_NOTES pitfall 5) that
they include the predicted-mean term, so scheduling depends on the estimate, not only on dt.
"""
from __future__ import annotations

import numba


# Hot-path helpers are inlined into their callers; they allocate nothing (tuples, not scratch).
_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def _dot_row(m, r, v):
    """(M v)_r, summed in column order."""
    s = 0.0
    for k in range(6):
        s += m[r, k] * v[k]
    return s


@numba.njit(**_INLINE)
def _mat_vec(m, v):
    """M v (6x6 times 6) as a 6-tuple, so v may be overwritten by the result."""
    return (_dot_row(m, 0, v), _dot_row(m, 1, v), _dot_row(m, 2, v),
            _dot_row(m, 3, v), _dot_row(m, 4, v), _dot_row(m, 5, v))


@numba.njit(**_INLINE)
def _times_row(m, e, r):
    """Row r of M E as a 6-tuple; zero entries of M are skipped (the sums keep their order)."""
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    t4 = 0.0
    t5 = 0.0
    for k in range(6):
        mk = m[r, k]
        if mk != 0.0:
            t0 += mk * e[k, 0]
            t1 += mk * e[k, 1]
            t2 += mk * e[k, 2]
            t3 += mk * e[k, 3]
            t4 += mk * e[k, 4]
            t5 += mk * e[k, 5]
    return (t0, t1, t2, t3, t4, t5)


@numba.njit(**_INLINE)
def _column_terms(acc, rows, k, mk):
    """acc_r + rows_r[k] mk for the six rows r: the k-th terms of column c of (M E) M^T, with
    mk = M[c, k]. Nothing is added when mk is zero."""
    if mk == 0.0:
        return acc
    return (acc[0] + rows[0][k] * mk, acc[1] + rows[1][k] * mk, acc[2] + rows[2][k] * mk,
            acc[3] + rows[3][k] * mk, acc[4] + rows[4][k] * mk, acc[5] + rows[5][k] * mk)


@numba.njit(**_INLINE)
def _store_column(col, q, c, out):
    """out[:, c] = col (+ q[:, c] unless q is None)."""
    if q is None:
        out[0, c] = col[0]
        out[1, c] = col[1]
        out[2, c] = col[2]
        out[3, c] = col[3]
        out[4, c] = col[4]
        out[5, c] = col[5]
    else:
        out[0, c] = col[0] + q[0, c]
        out[1, c] = col[1] + q[1, c]
        out[2, c] = col[2] + q[2, c]
        out[3, c] = col[3] + q[3, c]
        out[4, c] = col[4] + q[4, c]
        out[5, c] = col[5] + q[5, c]


@numba.njit(**_INLINE)
def _sandwich_store(m, e, q, out):
    """out = M E M^T (+ Q unless q is None), 6x6; `out` may be `e` itself.

    M E is formed completely (as row tuples) before `out` is written. Zero entries of M are
    skipped: the sums keep their order, so the result is the dense product's, bit for bit, at a
    third of the cost for A and A^(c). (Tuples are only indexed by constants: a run-time index
    into a tuple can raise, and a possible exception stops numba from pruning reference counts.)
    """
    rows = (_times_row(m, e, 0), _times_row(m, e, 1), _times_row(m, e, 2),
            _times_row(m, e, 3), _times_row(m, e, 4), _times_row(m, e, 5))
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for c in range(6):
        col = _column_terms(zero, rows, 0, m[c, 0])
        col = _column_terms(col, rows, 1, m[c, 1])
        col = _column_terms(col, rows, 2, m[c, 2])
        col = _column_terms(col, rows, 3, m[c, 3])
        col = _column_terms(col, rows, 4, m[c, 4])
        col = _column_terms(col, rows, 5, m[c, 5])
        _store_column(col, q, c, out)


@numba.njit(**_INLINE)
def _sandwich_into(m, e, tmp, out):
    """out = M E M^T (6x6); `tmp` is not needed any more and left untouched."""
    _sandwich_store(m, e, None, out)


@numba.njit(**_INLINE)
def _sandwich_pos(m, e):
    """(M E M^T)[:2, :2] as (p00, p01, p10, p11) without forming the full product."""
    y00 = 0.0
    y01 = 0.0
    y10 = 0.0
    y11 = 0.0
    for k in range(6):
        ek0 = 0.0
        ek1 = 0.0
        for l in range(6):
            ek0 += e[k, l] * m[0, l]
            ek1 += e[k, l] * m[1, l]
        y00 += m[0, k] * ek0
        y01 += m[0, k] * ek1
        y10 += m[1, k] * ek0
        y11 += m[1, k] * ek1
    return y00, y01, y10, y11


@numba.njit(**_INLINE)
def _store_moments(qo, qc, r, c, mm, so, sc, q_w, f_cl):
    """Entry (r, c) of Q^(o) = m m^T + A E A^T + Q_w and Q^(c) = m m^T + A^(c) E A^(c)T + F + Q_w
    (eq. 29), F = (BK) R_eta (BK)^T."""
    qo[r, c] = mm + so + q_w[r, c]
    qc[r, c] = mm + sc + f_cl[r, c] + q_w[r, c]


@numba.njit(**_INLINE)
def predicted_position_moments(a, a_pred, f_cl, q_w, xbar, e, qc, qo):
    """Q^(c)_dq, Q^(o)_dq at t+1 (eq. 29, 30): the 2x2 position blocks of both second moments.

    `a_pred` is A^(c) (or A for the system without control), `f_cl` = (BK) R_eta (BK)^T.
    """
    m0 = 0.0
    m1 = 0.0
    for k in range(6):
        m0 += a_pred[0, k] * xbar[k]
        m1 += a_pred[1, k] * xbar[k]
    o00, o01, o10, o11 = _sandwich_pos(a, e)
    c00, c01, c10, c11 = _sandwich_pos(a_pred, e)
    _store_moments(qo, qc, 0, 0, m0 * m0, o00, c00, q_w, f_cl)
    _store_moments(qo, qc, 0, 1, m0 * m1, o01, c01, q_w, f_cl)
    _store_moments(qo, qc, 1, 0, m1 * m0, o10, c10, q_w, f_cl)
    _store_moments(qo, qc, 1, 1, m1 * m1, o11, c11, q_w, f_cl)


@numba.njit(**_INLINE)
def open_loop_moment_ahead(a, a_pred, q_w, xbar, e, steps, work, out):
    """Q^(o)_dq at t+steps (steps >= 1) if the UAV_A stays in open loop until then: eq. (29)
    with dt_c + steps - 1, i.e. m m^T + A E' A^T + Q_w with E' = E propagated steps - 1 slots
    (eq. 15) and m = (A^(c))^steps x_bar (eq. 13). `work` is 6x6 scratch (it ends as E');
    writes the 2x2 `out`. steps = 1 gives the Q^(o) of predicted_position_moments."""
    for r in range(6):
        for c in range(6):
            work[r, c] = e[r, c]
    m = (xbar[0], xbar[1], xbar[2], xbar[3], xbar[4], xbar[5])
    for _ in range(steps - 1):
        _sandwich_store(a, work, q_w, work)
        m = _mat_vec(a_pred, m)
    m = _mat_vec(a_pred, m)
    p00, p01, p10, p11 = _sandwich_pos(a, work)
    out[0, 0] = m[0] * m[0] + p00 + q_w[0, 0]
    out[0, 1] = m[0] * m[1] + p01 + q_w[0, 1]
    out[1, 0] = m[1] * m[0] + p10 + q_w[1, 0]
    out[1, 1] = m[1] * m[1] + p11 + q_w[1, 1]


@numba.njit(**_INLINE)
def restart(xhat, r_eta, xbar, e):
    """After a successful sensing the prediction restarts from the estimate (dt_c = 0):
    x_bar <- x^, E <- R_eta (the estimation error covariance, eq. 10)."""
    for r in range(6):
        xbar[r] = xhat[r]
        for c in range(6):
            e[r, c] = r_eta[r, c]


@numba.njit(**_INLINE)
def propagate(a, a_pred, q_w, xbar, e):
    """One slot of prediction: x_bar <- A^(c) x_bar (eq. 13), E <- A E A^T + Q_w (eq. 15)."""
    x0, x1, x2, x3, x4, x5 = _mat_vec(a_pred, xbar)
    xbar[0] = x0
    xbar[1] = x1
    xbar[2] = x2
    xbar[3] = x3
    xbar[4] = x4
    xbar[5] = x5
    _sandwich_store(a, e, q_w, e)


@numba.njit(**_INLINE)
def advance(a, a_pred, q_w, r_eta, closed_loop, xhat, xbar, e):
    """One slot of eq. (13) and (15), in place.

    Closed loop (successful sensing): x_bar <- A^(c) x^, E <- A R_eta A^T + Q_w (dt_c <- 1).
    Open loop: x_bar <- A^(c) x_bar, E <- A E A^T + Q_w (dt_c <- dt_c + 1).
    Allocates nothing.
    """
    if closed_loop:
        restart(xhat, r_eta, xbar, e)
    propagate(a, a_pred, q_w, xbar, e)

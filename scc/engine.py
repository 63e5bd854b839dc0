"""The batch engine: a scenario run for N slots under one scheme, compiled slot loop.

It simulates exactly what the SIL does (true state with process noise, measured ranges and
sensors, ML estimation, Rayleigh draws, blocklength, success draws) from the named streams of
:mod:`scc.streams`, calling the per-role slot functions of :mod:`scc.slot` (inlined into one compiled loop).
Random numbers are drawn per chunk of slots straight into preallocated stream-major buffers
(one contiguous (chunk, width) block per stream), so memory stays flat in the number of slots
when traces are off.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numba
import numpy as np

from . import streams
from .config import Scenario
from .channel import snr
from .dynamics import step_truth
from .metrics import Metrics, Totals
from .scheduling import NONE, SCHEME_CODES
from .slot import cc_close, cc_plan, link_delivery, ue_errors, vehicle_sense
from .world import World

TRACE_FIELDS = ("phi", "success", "blocked", "symbols", "kappa", "gamma", "x", "u",
                "qc_diag", "qo_diag", "exp_mse", "ils_err")


@dataclass
class CcState:
    """What the CC knows of every UAV_A: prediction x_bar (eq. 13) and its error covariance E."""

    xbar: np.ndarray
    e: np.ndarray

    @classmethod
    def initial(cls, n_uav: int) -> "CcState":
        """The mission starts with every UAV_A at rest at its HP, known to the CC (E = 0)."""
        return cls(np.zeros((n_uav, 6)), np.zeros((n_uav, 6, 6)))


@dataclass
class RunStreams:
    """Every random stream of a run, named after its physical source (1-based indices)."""

    process: list[streams.Stream]
    sensor: list[streams.Stream]
    fading: list[streams.Stream]
    transmission: list[streams.Stream]
    ue: list[streams.Stream]

    @classmethod
    def for_world(cls, world: World, seed: int) -> "RunStreams":
        n_s = world.serving.shape[1]
        return cls(
            [streams.process_noise(seed, j + 1) for j in range(world.n_uav)],
            [streams.sensor_noise(seed, j + 1) for j in range(world.n_uav)],
            [streams.fading(seed, i + 1) for i in range(world.n_beacon)],
            [streams.transmission(seed, j + 1) for j in range(world.n_uav)],
            [streams.ue_ranging(seed, m + 1, n_s) for m in range(world.n_ue)],
        )

    def groups(self) -> tuple[list[streams.Stream], ...]:
        return self.process, self.sensor, self.fading, self.transmission, self.ue

    def take(self, n: int):
        """The next n slots of every stream, slot-major: (n, n_streams, width) per group."""
        def stack(ss):
            return np.ascontiguousarray(np.stack([s.take(n) for s in ss], axis=1))
        return (stack(self.process), stack(self.sensor), stack(self.fading)[:, :, 0],
                stack(self.transmission), stack(self.ue))

    def buffers(self, chunk: int) -> tuple[np.ndarray, ...]:
        """Stream-major buffers for `chunk` slots: (n_streams, chunk, width) per group."""
        return tuple(np.empty((len(g), chunk, g[0].width)) for g in self.groups())

    def fill(self, bufs: tuple[np.ndarray, ...], n: int) -> tuple[np.ndarray, ...]:
        """Draw the next n slots of every stream into bufs[g][i, :n] (no intermediate copies)."""
        for group, buf in zip(self.groups(), bufs):
            for i, stream in enumerate(group):
                stream.fill(buf[i, :n])
        return bufs


@dataclass
class Result:
    metrics: Metrics
    traces: dict[str, np.ndarray] | None = None
    world: World | None = field(default=None, repr=False)


def alloc_traces(n: int, w: World) -> dict[str, np.ndarray]:
    na, m, nb = w.n_uav, w.n_ue, w.n_beacon
    return {
        "phi": np.zeros((n, na), np.bool_), "success": np.zeros((n, na), np.bool_),
        "blocked": np.zeros((n, na), np.bool_), "symbols": np.zeros((n, na)),
        "kappa": np.zeros((n, na)), "gamma": np.zeros((n, nb)), "x": np.zeros((n, na, 6)),
        "u": np.zeros((n, na, 2)), "qc_diag": np.zeros((n, na, 2)), "qo_diag": np.zeros((n, na, 2)),
        "exp_mse": np.zeros((n, m)), "ils_err": np.zeros((n, m)),
    }


@numba.njit(cache=True, error_model="numpy")
def run_chunk(t0, n, scheme, interval, lam2, a, b, a_pred, k_gain, limit, q_w, l_w, r_eta, f_cl,
              hps, beacons, triples, tri_beacons, served_h, served_sigma2, served_count,
              mean_snr, q_inv, data_bits, cap, forced_loss, serving, ue_h, ue_s, ue_base, ues,
              ue_guess, h_v, sigma_d, sigma_v, sigma_a, sigma_r, ml_tol, ml_iter, ils_tol,
              ils_iter, mse_req, wz, sz, fade, tu, uz, blocked, x, xbar, e,
              n_sched, n_succ, symbols, fail_ue, tot, trace, tr_phi, tr_succ, tr_symbols, tr_kappa,
              tr_gamma, tr_x, tr_u, tr_qc, tr_qo, tr_mse, tr_err):
    """Slots t0 .. t0+n-1. tot = [max_exp_mse, max_err, cap_hits, sum_err2, err_count].

    Random draws are stream-major: wz[j, s] is slot s of UAV_A j's process-noise stream, etc.
    tri_beacons[j] = beacons[triples[j]].
    """
    n_a = x.shape[0]
    m_ue = ues.shape[0]
    n_b = fade.shape[0]
    phi = np.zeros(n_a, np.bool_)
    theta = np.zeros((n_a, 3))
    ps = np.zeros((n_a, 3))
    cap_hit = np.zeros((n_a, 3), np.bool_)
    kap = np.zeros(n_a)
    qc = np.zeros((n_a, 2, 2))
    qo = np.zeros((n_a, 2, 2))
    p_cl = np.zeros(n_a)
    exp_mse = np.zeros(m_ue)
    success = np.zeros(n_a, np.bool_)
    delivered = np.zeros(3, np.bool_)
    ranges = np.zeros((n_a, 3))
    kin = np.zeros((n_a, 4))
    xhat = np.zeros((n_a, 6))
    u = np.zeros((n_a, 2))
    x_new = np.zeros(6)
    err = np.zeros(m_ue)
    gains = np.zeros(n_b)
    z_ue = np.zeros((m_ue, uz.shape[2]))
    for s in range(n):
        t = t0 + s
        for i in range(n_b):
            gains[i] = fade[i, s, 0]
        cc_plan(scheme, t, interval, lam2, a, a_pred, q_w, f_cl, xbar, e, served_h, served_sigma2,
                served_count, triples, mean_snr, gains, q_inv, data_bits, cap, serving, ue_h,
                ue_s, ue_base, phi, theta, ps, cap_hit, kap, qc, qo, p_cl, exp_mse)
        for m in range(m_ue):
            if exp_mse[m] > mse_req:
                fail_ue[m] += 1
            if exp_mse[m] > tot[0]:
                tot[0] = exp_mse[m]
        for j in range(n_a):
            success[j] = False
            if phi[j]:
                n_sched[j] += 1
                for k in range(3):
                    symbols[j] += theta[j, k]
                    if cap_hit[j, k]:
                        tot[2] += 1
                link_delivery(ps[j], tu[j, s], blocked[s, j], forced_loss, delivered)
                success[j] = delivered[0] and delivered[1] and delivered[2]
                if success[j]:
                    n_succ[j] += 1
                    vehicle_sense(x[j], hps[j], tri_beacons[j], sigma_d, sigma_v, sigma_a,
                                  sz[j, s], ranges[j], kin[j])
        cc_close(scheme, success, ranges, kin, beacons, triples, hps, ml_tol, ml_iter, k_gain,
                 limit, a, a_pred, q_w, r_eta, xbar, e, xhat, u)
        if trace:
            for j in range(n_a):
                tr_phi[s, j] = phi[j]
                tr_succ[s, j] = success[j]
                tr_symbols[s, j] = theta[j, 0] + theta[j, 1] + theta[j, 2]
                tr_kappa[s, j] = kap[j]
                for c in range(6):
                    tr_x[s, j, c] = x[j, c]
                tr_u[s, j, 0] = u[j, 0]
                tr_u[s, j, 1] = u[j, 1]
                for c in range(2):
                    tr_qc[s, j, c] = qc[j, c, c]
                    tr_qo[s, j, c] = qo[j, c, c]
            for i in range(n_b):
                tr_gamma[s, i] = snr(mean_snr[i], gains[i])
            for m in range(m_ue):
                tr_mse[s, m] = exp_mse[m]
        for j in range(n_a):
            step_truth(a, b, l_w, x[j], u[j], wz[j, s], x_new)
            for c in range(6):
                x[j, c] = x_new[c]
        for m in range(m_ue):
            for i in range(z_ue.shape[1]):
                z_ue[m, i] = uz[m, s, i]
        ue_errors(x, hps, ues, serving, ue_guess, h_v, sigma_r, z_ue, ils_tol, ils_iter, err)
        for m in range(m_ue):
            if err[m] > tot[1]:
                tot[1] = err[m]
            tot[3] += err[m] * err[m]
            tot[4] += 1
            if trace:
                tr_err[s, m] = err[m]


def _dummy_traces(w: World) -> dict[str, np.ndarray]:
    return alloc_traces(1, w)


def run(sc: Scenario, slots: int | None = None, seed: int | None = None,
        scheme: str | None = None, traces: bool = False, chunk: int = 4096,
        progress: Callable[[int, int], None] | None = None, world: World | None = None) -> Result:
    """Run `sc` (with optional slot/seed/scheme overrides) and return its metrics (and traces)."""
    n_total = sc.slots if slots is None else int(slots)
    seed = sc.seed if seed is None else int(seed)
    scheme_name = sc.scheme.name if scheme is None else scheme
    if scheme_name not in SCHEME_CODES:
        raise ValueError(f"unknown scheme {scheme_name!r}; choose one of {sorted(SCHEME_CODES)}")
    code = SCHEME_CODES[scheme_name]
    w = world or World.build(sc)
    p, s, pos = w.plant, sc.sensing, sc.positioning
    a_pred = p.a if code == NONE else p.a_cl
    b_truth = np.zeros_like(p.b) if code == NONE else p.b   # Sec. V-A: B u removed
    rs = RunStreams.for_world(w, seed)
    state = CcState.initial(w.n_uav)
    x = np.zeros((w.n_uav, 6))
    n_sched = np.zeros(w.n_uav, np.int64)
    n_succ = np.zeros(w.n_uav, np.int64)
    symbols = np.zeros(w.n_uav)
    fail_ue = np.zeros(w.n_ue, np.int64)
    tot = np.zeros(5)
    all_traces: list[dict[str, np.ndarray]] = []
    bufs = rs.buffers(max(1, min(chunk, n_total)))
    tri_beacons = np.ascontiguousarray(w.beacons[w.triples])
    dummy = _dummy_traces(w)
    done = 0
    while done < n_total:
        n = min(chunk, n_total - done)
        wz, sz, fade, tu, uz = rs.fill(bufs, n)
        blocked = w.blocked_mask(done, n)
        tr = alloc_traces(n, w) if traces else dummy
        run_chunk(done, n, code, sc.scheme.periodic_interval_slots, sc.scheme.scaling_factor**2,
                  p.a, b_truth, a_pred, p.k, p.accel_limit, p.q_w, p.q_w_chol, w.r_eta, w.f_cl,
                  w.hps, w.beacons, w.triples, tri_beacons, w.served_h, w.served_sigma2,
                  w.served_count, w.mean_snr, w.q_inv, float(sc.radio.data_bits),
                  float(sc.radio.max_blocklength_symbols), sc.faults.forced_loss_rate,
                  w.serving, w.ue_h, w.ue_s, w.ue_base, w.ues, w.ue_guess,
                  sc.geometry.altitude_m, np.sqrt(s.range_variance_m2), s.velocity_std_mps,
                  s.acceleration_std_mps2, np.sqrt(pos.ue_range_variance_m2), s.ml_tolerance_m,
                  s.ml_max_iterations, pos.ils_tolerance_m, pos.ils_max_iterations,
                  pos.mse_req_m2, wz, sz, fade, tu, uz, blocked, x, state.xbar, state.e,
                  n_sched, n_succ, symbols, fail_ue, tot, traces, tr["phi"], tr["success"],
                  tr["symbols"], tr["kappa"], tr["gamma"], tr["x"], tr["u"], tr["qc_diag"],
                  tr["qo_diag"], tr["exp_mse"], tr["ils_err"])
        if traces:
            tr["blocked"] = blocked
            all_traces.append(tr)
        done += n
        if progress is not None:
            progress(done, n_total)
    totals = Totals(slots=n_total, slot_s=sc.dynamics.slot_s, schedules=n_sched,
                    successes=n_succ, symbols=symbols, failures_per_ue=fail_ue,
                    max_expected_mse=tot[0], max_position_error=tot[1],
                    cap_hits=int(tot[2]), sum_err2=tot[3], err_count=int(tot[4]))
    metrics = Metrics.from_totals(totals, scheme=scheme_name, seed=seed, scenario=sc.name)
    merged = None
    if traces:
        merged = {k: np.concatenate([t[k] for t in all_traces]) for k in TRACE_FIELDS}
    return Result(metrics, merged, w)

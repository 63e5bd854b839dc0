"""The typed records the slot kernels take (NamedTuples of arrays and scalars; numba compiles
them as structs, so a kernel takes a handful of records instead of dozens of arrays).

* :class:`CcModel`       what the CC uses every slot: the plant as the CC models it, the
                         sensing and positioning constants of every UAV_A and UE, the radio;
* :class:`CcState`       the CC's prediction of every UAV_A (x_bar of eq. 13, error covariance E);
* :class:`Plan`          the CC's decisions of one slot (schedule, blocklengths, E{MSE});
* :class:`Close`         the end of the slot at the CC (reports, estimates, commands);
* :class:`Truth`, :class:`UeModel`, :class:`Draws`  what the batch engine adds (the true
                         dynamics, the UEs' fixes, its random buffers).

The scheme's parameters are :class:`scc.schemes.params.SchemeParams`, the traces
:class:`scc.trace.Traces`.

Indices are 0-based (the paper's are 1-based). Every builder takes the :class:`~scc.world.World`.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .world import World


class RadioModel(NamedTuple):
    """The UAV_B -> BS link budget of eq. (70)-(72) (scalars only)."""

    data_bits: float            # D
    cap: float                  # per-link blocklength cap (MODEL_NOTES pitfall 3)
    integer: bool               # round theta up to whole symbols (radio.integer_blocklength)


class CcModel(NamedTuple):
    """Constants of the CC's per-slot work (eq. 13-15, 29-30, 37-39, 50-52, 70-72)."""

    a: np.ndarray               # A (6, 6), eq. (11)
    a_pred: np.ndarray          # A^(c) = A + BK (eq. 27); A when the scheme does not control
    q_w: np.ndarray             # Q_w (6, 6), eq. (66)-(68)
    k_gain: np.ndarray          # K (2, 6), u = K x
    accel_limit: float          # |u| clip (vehicle limit)
    controlled: bool            # False: the conventional system, no command (Sec. V-A)
    f_cl: np.ndarray            # (N_A, 6, 6) (BK) R_eta,j (BK)^T
    r_eta: np.ndarray           # (N_A, 6, 6) R_eta,j, eq. (10)
    served_h: np.ndarray        # (N_A, M, 2) h_m^j of the UEs UAV_A j serves (padded)
    served_sigma2: np.ndarray   # (N_A, M) their sigma^2_dq,m (eq. 47)
    served_count: np.ndarray    # (N_A,)
    triples: np.ndarray         # (N_A, 3) UAV_B indices sensing each UAV_A
    beacons: np.ndarray         # (N_B, 2)
    hps: np.ndarray             # (N_A, 2)
    mean_snr: np.ndarray        # (N_B,) (P_t/N_0) beta_0 d^-alpha
    radio: RadioModel
    serving: np.ndarray         # (M, N_A^U) UAV_A serving each UE
    ue_h: np.ndarray            # (M, N_A^U, 2)
    ue_s: np.ndarray            # (M, 2, N_A^U) S(p_m)
    ue_base: np.ndarray         # (M,) sigma_r^2 tr P(p_m)
    mse_req: float              # MSE_req (service failure threshold)
    ml_tol: float               # ML (iterative LS) tolerance, m
    ml_iter: int

    @classmethod
    def build(cls, w: World, controlled: bool) -> "CcModel":
        sc, p = w.scenario, w.plant
        return cls(p.a, p.a_cl if controlled else p.a, p.q_w, p.k, p.accel_limit, controlled,
                   w.f_cl, w.r_eta, w.served_h, w.served_sigma2, w.served_count, w.triples,
                   w.beacons, w.hps, w.mean_snr,
                   RadioModel(float(sc.radio.data_bits), float(sc.radio.max_blocklength_symbols),
                              bool(sc.radio.integer_blocklength)),
                   w.serving, w.ue_h, w.ue_s, w.ue_base, float(sc.positioning.mse_req_m2),
                   float(sc.sensing.ml_tolerance_m), int(sc.sensing.ml_max_iterations))


class CcState(NamedTuple):
    """What the CC knows of every UAV_A: x_bar (eq. 13) and the covariance E of x - x_bar."""

    xbar: np.ndarray            # (N_A, 6)
    e: np.ndarray               # (N_A, 6, 6)

    @classmethod
    def initial(cls, n_uav: int) -> "CcState":
        """The mission starts with every UAV_A at rest at its HP, known to the CC (E = 0)."""
        return cls(np.zeros((n_uav, 6)), np.zeros((n_uav, 6, 6)))


class Plan(NamedTuple):
    """The CC's decisions for one slot (written by scc.slot.cc_plan and the scheme)."""

    phi: np.ndarray             # (N_A,) bool, eq. (51)
    theta: np.ndarray           # (N_A, 3) symbols per sensing link, eq. (52)
    ps: np.ndarray              # (N_A, 3) P^(s) of each link, eq. (70)
    cap_hit: np.ndarray         # (N_A, 3) bool
    kappa: np.ndarray           # (N_A,) eq. (50)
    qc: np.ndarray              # (N_A, 2, 2) Q^(c)_dq,t+1, eq. (29)-(30)
    qo: np.ndarray              # (N_A, 2, 2) Q^(o)_dq,t+1
    p_cl: np.ndarray            # (N_A,) P^(c), eq. (37)
    exp_mse: np.ndarray         # (M,) E{MSE_m,t+1}, eq. (38)
    gamma: np.ndarray           # (N_B,) SNR of every UAV_B link in the slot, eq. (69)
    target: np.ndarray          # (N_A,) Q^-1(1 - per-link target) of each scheduled UAV_A
    ahead: np.ndarray           # (N_A, 1 + lookahead) QoS ratios g(Q^c_t+1), g(Q^o_t+k)
    work: np.ndarray            # (3, N_A^U) scratch of the E{MSE} sums
    scratch: np.ndarray         # (8, 6) scratch (the look-ahead's E and moment)

    @classmethod
    def alloc(cls, w: World, lookahead: int = 0) -> "Plan":
        na, m = w.n_uav, w.n_ue
        return cls(np.zeros(na, np.bool_), np.zeros((na, 3)), np.zeros((na, 3)),
                   np.zeros((na, 3), np.bool_), np.zeros(na), np.zeros((na, 2, 2)),
                   np.zeros((na, 2, 2)), np.zeros(na), np.zeros(m), np.zeros(w.n_beacon),
                   np.zeros(na), np.zeros((na, 1 + lookahead)),
                   np.zeros((3, w.serving.shape[1])), np.zeros((8, 6)))


class Close(NamedTuple):
    """The end of a slot at the CC: which sensings succeeded, their reports, what it did."""

    success: np.ndarray         # (N_A,) bool: all three reports arrived
    ranges: np.ndarray          # (N_A, 3) measured ranges (eq. 2), float32-rounded
    kin: np.ndarray             # (N_A, 4) measured velocity and acceleration (eq. 8)
    xhat: np.ndarray            # (N_A, 6) ML estimate (eq. 9) of the UAV_A sensed
    u: np.ndarray               # (N_A, 2) command u = K x (eq. 14)

    @classmethod
    def alloc(cls, n_uav: int) -> "Close":
        return cls(np.zeros(n_uav, np.bool_), np.zeros((n_uav, 3)), np.zeros((n_uav, 4)),
                   np.zeros((n_uav, 6)), np.zeros((n_uav, 2)))


class Truth(NamedTuple):
    """The true world the batch engine simulates (what the SIL's vehicles and link emulator do)."""

    a: np.ndarray               # A
    b: np.ndarray               # B (zero for the conventional system: B u removed)
    l_w: np.ndarray             # Cholesky factor of Q_w
    hps: np.ndarray             # (N_A, 2)
    tri_beacons: np.ndarray     # (N_A, 3, 2) beacons[triples[j]]
    sigma_d: float
    sigma_v: float
    sigma_a: float

    @classmethod
    def build(cls, w: World, controlled: bool) -> "Truth":
        p, s = w.plant, w.scenario.sensing
        return cls(p.a, p.b if controlled else np.zeros_like(p.b), p.q_w_chol, w.hps,
                   np.ascontiguousarray(w.beacons[w.triples]), float(np.sqrt(s.range_variance_m2)),
                   float(s.velocity_std_mps), float(s.acceleration_std_mps2))


class UeModel(NamedTuple):
    """The UEs' TWR ranging and ILS fix (eq. 16-23), with the scratch space of the fixes."""

    hps: np.ndarray             # (N_A, 2): the UEs range to UAV_A but solve against the HPs
    ues: np.ndarray             # (M, 2) true UE positions
    serving: np.ndarray         # (M, N_A^U)
    guess: np.ndarray           # (M, 2) ILS start: centroid of the serving HPs
    h_v: float                  # UAV_A altitude
    sigma_r: float
    tol: float
    max_iter: int
    ranges: np.ndarray          # (M, N_A^U) scratch: the UEs' measured ranges
    fix: np.ndarray             # (M, 2) scratch: the ILS fixes
    iterations: np.ndarray      # (M,) int64 scratch
    going: np.ndarray           # (M,) bool scratch

    @classmethod
    def build(cls, w: World) -> "UeModel":
        sc = w.scenario
        pos = sc.positioning
        m, n_s = w.serving.shape
        return cls(w.hps, w.ues, w.serving, w.ue_guess, float(sc.geometry.altitude_m),
                   float(np.sqrt(pos.ue_range_variance_m2)), float(pos.ils_tolerance_m),
                   int(pos.ils_max_iterations), np.zeros((m, n_s)), np.zeros((m, 2)),
                   np.zeros(m, np.int64), np.zeros(m, np.bool_))


class Draws(NamedTuple):
    """Stream-major random buffers of a chunk: [stream, slot, value] (scc.streams)."""

    process: np.ndarray         # (N_A, n, 6)
    sensor: np.ndarray          # (N_A, n, 7)
    fading: np.ndarray          # (N_B, n, 1)
    transmission: np.ndarray    # (N_A, n, 3)
    ue: np.ndarray              # (M, n, N_A^U)

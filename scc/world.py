"""The scenario turned into numbers: positions, anchor choices and every per-UAV_A / per-UE
constant the models need. Built once per run; the batch engine and each SIL process build it
from the same config, so they all hold the same constants."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .models.channel import mean_snr
from .config import Scenario
from .models.dynamics import Plant
from .models.geometry import min_hdop_subset
from .models.positioning import UeGeometry, projected_threshold
from .models.sensing import crlb, noise_cov


def beacon_positions(count: int, radius: float, first_angle_deg: float) -> np.ndarray:
    """UAV_B evenly spaced on the circle (Sec. V)."""
    ang = np.deg2rad(first_angle_deg) + 2 * np.pi * np.arange(count) / count
    return radius * np.column_stack([np.cos(ang), np.sin(ang)])


def bs_positions(beacons: np.ndarray, distance: float) -> np.ndarray:
    """One BS per UAV_B, `distance` further out along the same ray (MODEL_NOTES)."""
    r = np.linalg.norm(beacons, axis=1, keepdims=True)
    return beacons * (r + distance) / r


def ue_positions(sc: Scenario) -> np.ndarray:
    g = sc.geometry
    if g.ue_positions_m is not None:
        return np.asarray(g.ue_positions_m, dtype=float)
    rng = np.random.Generator(np.random.PCG64(g.ue_seed))
    half = g.ue_square_side_m / 2
    return rng.uniform(-half, half, size=(g.ue_count, 2))


@dataclass(frozen=True)
class World:
    """All constants of a scenario (indices here are 0-based; the paper's are 1-based)."""

    scenario: Scenario
    plant: Plant
    hps: np.ndarray              # (N_A, 2) hovering points
    beacons: np.ndarray          # (N_B, 2)
    bss: np.ndarray              # (N_B, 2)
    ues: np.ndarray              # (M, 2)
    triples: np.ndarray          # (N_A, 3) beacon indices of each UAV_A (min HDOP)
    r_eta: np.ndarray            # (N_A, 6, 6) eq. (10)
    f_cl: np.ndarray             # (N_A, 6, 6) (BK) R_eta (BK)^T
    serving: np.ndarray          # (M, N_A^U) UAV_A indices serving each UE (min HDOP)
    ue_h: np.ndarray             # (M, N_A^U, 2) h_m^j(p_m)
    ue_s: np.ndarray             # (M, 2, N_A^U) S(p_m)
    ue_base: np.ndarray          # (M,) sigma_r^2 tr P(p_m)
    ue_sigma2: np.ndarray        # (M,) sigma^2_dq,m (eq. 47)
    ue_guess: np.ndarray         # (M, 2) ILS initial guess: centroid of serving HPs
    served_h: np.ndarray         # (N_A, M, 2) h of the UEs each UAV_A serves (padded)
    served_sigma2: np.ndarray    # (N_A, M)
    served_count: np.ndarray     # (N_A,)
    mean_snr: np.ndarray         # (N_B,)

    @property
    def n_uav(self) -> int:
        return len(self.hps)

    @property
    def n_ue(self) -> int:
        return len(self.ues)

    @property
    def n_beacon(self) -> int:
        return len(self.beacons)

    def beacons_of(self, j: int) -> np.ndarray:
        return self.beacons[self.triples[j]]

    def slot_time_s(self, t: int) -> float:
        """Slot t (0-based) ends at (t + 1) dt: the paper's slot numbering 1, 2, ... in seconds."""
        return (t + 1) * self.scenario.dynamics.slot_s

    @classmethod
    def build(cls, sc: Scenario) -> "World":
        g, d, s, p, r = sc.geometry, sc.dynamics, sc.sensing, sc.positioning, sc.radio
        plant = Plant.build(d.lag_time_constant_s, d.slot_s, d.process_noise_intensity_x_m2ps3,
                            d.process_noise_intensity_y_m2ps3, sc.control.lqr_state_weights,
                            sc.control.lqr_input_weights, d.accel_limit_mps2, d.discretisation)
        hps = np.asarray(g.hovering_points_m, dtype=float)
        beacons = beacon_positions(g.beacon_count, g.beacon_circle_radius_m, g.beacon_first_angle_deg)
        bss = bs_positions(beacons, g.beacon_to_bs_distance_m)
        ues = ue_positions(sc)
        h_v = g.altitude_m
        triples = np.array([min_hdop_subset(q, h_v, beacons, h_v, 3) for q in hps])
        bk = plant.b @ plant.k
        r_eta = np.array([noise_cov(crlb(q, beacons[t], h_v, s.range_variance_m2),
                                    s.velocity_std_mps, s.acceleration_std_mps2)
                          for q, t in zip(hps, triples)])
        f_cl = np.array([bk @ re @ bk.T for re in r_eta])
        n_s = p.serving_uavs
        serving = np.array([min_hdop_subset(u, 0.0, hps, h_v, n_s) for u in ues])
        geo = [UeGeometry.at(u, hps[sv], h_v) for u, sv in zip(ues, serving)]
        ue_h = np.array([x.h for x in geo])
        ue_s = np.array([x.s for x in geo])
        trace_p = np.array([x.trace_p for x in geo])
        ue_base = p.ue_range_variance_m2 * trace_p
        ue_sigma2 = np.array([projected_threshold(p.mse_req_m2, p.ue_range_variance_m2, tp)
                              for tp in trace_p])
        ue_guess = np.array([hps[sv].mean(axis=0) for sv in serving])
        n_a, m = len(hps), len(ues)
        served_h = np.zeros((n_a, m, 2))
        served_sigma2 = np.zeros((n_a, m))
        served_count = np.zeros(n_a, dtype=np.int64)
        for ue in range(m):
            for slot_idx, j in enumerate(serving[ue]):
                c = served_count[j]
                served_h[j, c] = ue_h[ue, slot_idx]
                served_sigma2[j, c] = ue_sigma2[ue]
                served_count[j] += 1
        link_distance = np.linalg.norm(bss - beacons, axis=1)
        snr = np.array([mean_snr(r.tx_power_dbm, r.noise_power_dbm, r.path_gain_db_at_1m, dist,
                                 r.path_loss_exponent) for dist in link_distance])
        return cls(sc, plant, hps, beacons, bss, ues, triples, r_eta, f_cl, serving, ue_h, ue_s,
                   ue_base, ue_sigma2, ue_guess, served_h, served_sigma2, served_count, snr)

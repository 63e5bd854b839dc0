"""UAV_B -> BS channel: mean path gain (MODEL_NOTES), Rayleigh fading and the SNR of eq. (69)."""
from __future__ import annotations

import numba


def db_to_linear(db: float) -> float:
    return 10.0 ** (db / 10.0)


def mean_power_gain(beta0_db: float, distance_m: float, alpha: float) -> float:
    """E|h|^2 scale: beta_0 d^-alpha (MODEL_NOTES: LoS air-to-ground, beta_0 at 1 m)."""
    return db_to_linear(beta0_db) * distance_m ** (-alpha)


def mean_snr(tx_power_dbm: float, noise_power_dbm: float, beta0_db: float, distance_m: float,
             alpha: float) -> float:
    """(P_t / N_0) * beta_0 d^-alpha: the SNR of eq. (69) for a unit small-scale gain."""
    return db_to_linear(tx_power_dbm - noise_power_dbm) * mean_power_gain(beta0_db, distance_m, alpha)


@numba.njit(cache=True, inline="always", error_model="numpy")
def snr(mean_snr_lin, fading_gain):
    """gamma_{i,t} = (P_t/N_0) |h_{i,t}|^2 (eq. 69), |h|^2 = mean gain x Exp(1) Rayleigh draw."""
    return mean_snr_lin * fading_gain

"""Numbers derived from experiment results, shared by the figures, the report and the tests.

Time conventions (README "Slots and time"): slot t (0-based) ends at (t+1) s. The trace ``dev``
[t] is the deviation at the start of slot t, i.e. at t s; ``exp_mse[t]`` (eq. 38) is the expected
MSE for the state after slot t and ``ils_err[t]`` the realised ILS error after slot t, both at
(t+1) s; the schedule of slot t is shown at (t+1) s (the paper's periodic sensing at 1 s, 8 s, ...).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .experiments import lp_name, mse_name


def series(result: dict, key: str) -> np.ndarray:
    return np.asarray(result["series"][key], dtype=float)


def slot_times(n: int) -> np.ndarray:
    """The end time of each slot, (t+1) s (1 s slots, Sec. V)."""
    return np.arange(1, n + 1, dtype=float)


def envelope_3sigma(result: dict, uav: int) -> np.ndarray:
    """±3σ of UAV_A `uav` (1-based) at t s, t = 0..N-1, per axis: shape (N, 2).

    σ² is the predicted second moment (eq. 29) of the deviation made in slot t-1 for slot t, of
    the mode actually taken: closed loop (Q^c) after a successful sensing, else open loop (Q^o).
    σ = 0 at 0 s (the mission starts at the HP, known to the CC)."""
    j = uav - 1
    succ = series(result, "success")[:, j].astype(bool)
    qc = series(result, "qc_diag")[:, j, :]
    qo = series(result, "qo_diag")[:, j, :]
    second = np.where(succ[:, None], qc, qo)
    out = np.zeros_like(second)
    out[1:] = 3.0 * np.sqrt(np.maximum(second[:-1], 0.0))
    return out


def deviation(result: dict, uav: int) -> np.ndarray:
    """Deviation (dq_x, dq_y) of UAV_A `uav` from its HP at t s, t = 0..N-1 (batch only)."""
    return series(result, "dev")[:, uav - 1, :]


def first_exceed_s(values: np.ndarray, limit: float) -> float | None:
    """The first time (s, slot end) a per-slot value exceeds `limit`; None if never."""
    idx = np.flatnonzero(np.asarray(values) > limit)
    return float(idx[0] + 1) if idx.size else None


def reduction(ours: float, reference: float) -> float | None:
    """1 - ours / reference (the paper's "x % lower"); None when the reference is 0."""
    if reference == 0:
        return None
    return 1.0 - ours / reference


def per_ue_reductions(ours: list[float], reference: list[float]) -> list[float | None]:
    return [reduction(a, b) for a, b in zip(ours, reference)]


def overall_rates(result: dict) -> tuple[float, float]:
    """(scheduling rate, symbols rate) per UAV_A per s over the run (Fig. 8c)."""
    m = result["metrics"]
    return m["scheduling_rate"], m["symbols_rate"]


def per_uav_rates(result: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per-UAV_A scheduling and symbols rates (Fig. 8a, 8b)."""
    per = result["metrics"]["per_uav"]
    return (np.array([u["scheduling_rate"] for u in per]),
            np.array([u["symbols_rate"] for u in per]))


def ue_stats(result: dict, ue: int) -> dict:
    """Max expected MSE, max and final ILS error, failure slots of UE `ue` (1-based)."""
    m = ue - 1
    mse = series(result, "exp_mse")[:, m]
    err = series(result, "ils_err")[:, m]
    return {"max_exp_mse": float(mse.max()), "final_exp_mse": float(mse[-1]),
            "max_err": float(err.max()), "final_err": float(err[-1])}


def uav_stats(result: dict, uav: int) -> dict:
    """Max |deviation| and max ±3σ envelope of UAV_A `uav` (Fig. 6b, 7a/b, 9a/b)."""
    env = envelope_3sigma(result, uav)
    out = {"max_envelope": float(env.max())}
    if "dev" in result["series"]:
        out["max_abs_dev"] = float(np.abs(deviation(result, uav)).max())
    return out


@dataclass(frozen=True)
class Agreement:
    """How a SIL run compares with the batch engine on the same scenario and seed."""

    same_schedule: bool
    same_outcomes: bool
    max_abs_exp_mse_diff: float
    max_abs_failure_rate_diff: float

    @property
    def agrees(self) -> bool:
        return (self.same_schedule and self.same_outcomes and self.max_abs_exp_mse_diff < 1e-6
                and self.max_abs_failure_rate_diff == 0.0)


def sil_agreement(batch: dict, sil: dict) -> Agreement:
    """Schedules, sensing outcomes, expected MSE traces and per-UE failure rates compared."""
    same_phi = bool(np.array_equal(series(batch, "phi"), series(sil, "phi")))
    same_succ = bool(np.array_equal(series(batch, "success"), series(sil, "success")))
    dmse = float(np.max(np.abs(series(batch, "exp_mse") - series(sil, "exp_mse"))))
    dfail = float(np.max(np.abs(np.subtract(batch["metrics"]["service_failure_rate_per_ue"],
                                            sil["metrics"]["service_failure_rate_per_ue"]))))
    return Agreement(same_phi, same_succ, dmse, dfail)


def sweep_curve(results: dict[str, dict], scheme: str, rmse: tuple[int, ...], key: str
                ) -> np.ndarray:
    """A metric along the MSE_req sweep of `scheme` (NaN where a point is missing)."""
    vals = []
    for r in rmse:
        res = results.get(mse_name(scheme, r))
        vals.append(np.nan if res is None else res["metrics"][key])
    return np.array(vals, dtype=float)


def lambda_p_grid(results: dict[str, dict], lams: tuple[float, ...], ps: tuple[float, ...],
                  key: str) -> np.ndarray:
    """A metric on the λ × P_req grid, shape (len(lams), len(ps)) (NaN where missing)."""
    grid = np.full((len(lams), len(ps)), np.nan)
    for i, lam in enumerate(lams):
        for k, p in enumerate(ps):
            res = results.get(lp_name(lam, p))
            if res is not None:
                grid[i, k] = res["metrics"][key]
    return grid

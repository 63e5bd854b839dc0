"""Summary metrics of a run: the JSON object `scc sim` and `scc sil` print (same keys)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Totals:
    """Counters accumulated over a run (per UAV_A arrays are 0-based)."""

    slots: int
    slot_s: float
    schedules: np.ndarray
    successes: np.ndarray
    symbols: np.ndarray
    failures_per_ue: np.ndarray
    max_expected_mse: float
    max_position_error: float
    cap_hits: int
    sum_err2: float
    err_count: int


@dataclass(frozen=True)
class Metrics:
    data: dict

    @classmethod
    def from_totals(cls, t: Totals, scheme: str, seed: int, scenario: str) -> "Metrics":
        duration = t.slots * t.slot_s
        sched_rate = t.schedules / duration
        sym_rate = t.symbols / duration
        n_sched = int(t.schedules.sum())
        fail = t.failures_per_ue / t.slots
        data = {
            "scenario": scenario,
            "scheme": scheme,
            "slots": int(t.slots),
            "seed": int(seed),
            "scheduling_rate": float(sched_rate.mean()),
            "symbols_rate": float(sym_rate.mean()),
            "sensing_success_rate": (float(t.successes.sum() / n_sched) if n_sched else None),
            "service_failure_rate": float(t.failures_per_ue.sum() / (t.slots * len(fail))),
            "service_failure_rate_per_ue": [float(v) for v in fail],
            "max_expected_mse": float(t.max_expected_mse),
            "max_position_error": float(t.max_position_error),
            "rms_position_error": float(np.sqrt(t.sum_err2 / t.err_count)) if t.err_count else None,
            "blocklength_cap_hits": int(t.cap_hits),
            "schedules": n_sched,
            "successes": int(t.successes.sum()),
            "per_uav": [
                {"uav": j + 1, "scheduling_rate": float(sched_rate[j]),
                 "symbols_rate": float(sym_rate[j]), "schedules": int(t.schedules[j]),
                 "successes": int(t.successes[j])}
                for j in range(len(t.schedules))
            ],
        }
        return cls(data)

    def __getitem__(self, key: str):
        return self.data[key]

"""An experiment's result from its units' outputs: the chunks' counts summed into rates."""
from __future__ import annotations

import numpy as np

from .experiments import SEEDS, Experiment


def combine_rates(parts: list[dict], slot_s: float = 1.0) -> dict:
    """Sum the counts of chunk metrics into one set of rates (schedules, symbols, failures)."""
    if len(parts) == 1:
        return dict(parts[0])
    slots = sum(p["slots"] for p in parts)
    duration = slots * slot_s
    n_uav = len(parts[0]["per_uav"])
    n_ue = len(parts[0]["service_failure_rate_per_ue"])
    sched = np.zeros(n_uav)
    succ = np.zeros(n_uav)
    sym = np.zeros(n_uav)
    fail = np.zeros(n_ue)
    err2 = 0.0
    for p in parts:
        d = p["slots"] * slot_s
        sched += [u["schedules"] for u in p["per_uav"]]
        succ += [u["successes"] for u in p["per_uav"]]
        sym += [u["symbols_rate"] * d for u in p["per_uav"]]
        fail += np.rint(np.asarray(p["service_failure_rate_per_ue"]) * p["slots"])
        err2 += (p["rms_position_error"] or 0.0) ** 2 * p["slots"] * n_ue
    n_sched = int(sched.sum())
    out = dict(parts[0])
    out.update({
        "slots": slots,
        "seed": [p["seed"] for p in parts],
        "scheduling_rate": float((sched / duration).mean()),
        "symbols_rate": float((sym / duration).mean()),
        "sensing_success_rate": float(succ.sum() / n_sched) if n_sched else None,
        "service_failure_rate": float(fail.sum() / (slots * n_ue)),
        "service_failure_rate_per_ue": (fail / slots).tolist(),
        "max_expected_mse": max(p["max_expected_mse"] for p in parts),
        "max_position_error": max(p["max_position_error"] for p in parts),
        "rms_position_error": float(np.sqrt(err2 / (slots * n_ue))),
        "blocklength_cap_hits": sum(p["blocklength_cap_hits"] for p in parts),
        "schedules": n_sched,
        "successes": int(succ.sum()),
        "per_uav": [{"uav": j + 1, "scheduling_rate": float(sched[j] / duration),
                     "symbols_rate": float(sym[j] / duration), "schedules": int(sched[j]),
                     "successes": int(succ[j])} for j in range(n_uav)],
    })
    return out


def combine(exp: Experiment, parts: list[dict]) -> dict:
    """The result of an experiment from its units' outputs (in unit order)."""
    result = {"metrics": combine_rates([p["metrics"] for p in parts]),
              "serving": parts[0]["serving"]}
    if len(parts) > 1:
        result["chunks"] = [p["metrics"] for p in parts]
    if exp.series:
        result["series"] = parts[0]["series"]
        if exp.name.endswith(SEEDS):
            result["seed_series"] = [p["series"] for p in parts]
    result["compute_s"] = float(sum(p.get("wall_s", 0.0) for p in parts))
    if "shared_run" in parts[0]:
        result["shared_run"] = parts[0]["shared_run"]
    if "sil_out" in parts[0]:
        result["sil_out"] = parts[0]["sil_out"]
    return result

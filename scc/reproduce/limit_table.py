"""The report's "Distance to the causal limit": every long run and MSE_req sweep point of the
proposed and optimized schemes beside the fewest symbols any causal scheme can spend on the
same scenario (:mod:`scc.schemes.limit`, docs/schemes.md "The causal limit")."""
from __future__ import annotations

import json

import numpy as np

from ..config import scenario_from_dict
from ..records import CcModel
from ..schemes.limit import limits
from ..world import World
from .experiments import SWEEP_RMSE_M, mse_name

SAMPLES = 100_000
"""Monte-Carlo slots of channel draws per UAV_A for each scenario's limits."""
SCHEMES = ("proposed", "optimized")


def _experiments(results: dict[str, dict]) -> list[str]:
    names = [f"fig08_long_{s}" for s in SCHEMES]
    names += [mse_name(s, r) for r in SWEEP_RMSE_M for s in SCHEMES]
    return [n for n in names if n in results]


def _limits_of(config: dict) -> tuple[float, float]:
    """(causal, oracle) symbols per UAV_A per second of a resolved scenario."""
    sc = scenario_from_dict(config)
    world = World.build(sc)
    lim = limits(world, CcModel.build(world, True), sc.scheme.success_rate, sc.seed, SAMPLES)
    slot_s = sc.dynamics.slot_s
    return (float(np.mean([x.causal for x in lim])) / slot_s,
            float(np.mean([x.oracle for x in lim])) / slot_s)


def _key(config: dict) -> str:
    """What the limits depend on: the scenario but its scheme's name and options."""
    c = dict(config)
    c["scheme"] = {"success_rate": config["scheme"]["success_rate"]}
    c.pop("slots", None)
    return json.dumps(c, sort_keys=True)


def limit_rows(results: dict[str, dict]) -> list[list[str]]:
    """[experiment, MSE_req, P_req, symbols/s, causal limit, above it, oracle limit] rows."""
    cache: dict[str, tuple[float, float]] = {}
    rows = []
    for name in _experiments(results):
        res = results[name]
        key = _key(res["config"])
        if key not in cache:
            cache[key] = _limits_of(res["config"])
        causal, oracle = cache[key]
        sym = res["metrics"]["symbols_rate"]
        rows.append([name, f"{res['config']['positioning']['mse_req_m2']:g} m²",
                     f"{res['config']['scheme']['success_rate']:.2f}", f"{sym:.2f}",
                     f"{causal:.2f}", f"{100 * (sym / causal - 1):+.1f} %", f"{oracle:.2f}"])
    return rows

"""SIL in real time at scale: N_A vehicles (several per process), 1 s slots, deadlines.

    python bench/bench_sil_realtime.py [--uavs 200] [--per-process 50] [--slots 30] [--scheme proposed]

Builds a scenario with N_A hovering points on a grid inside the beacon circle and 100 UEs,
runs `scc sil --realtime`, and prints the CC's per-slot compute time (median, p99), the missed
slot deadlines and the vehicles' failsafe entries.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.sil.launch import run_sil


def scenario(n_uav: int, per_process: int, slots: int, scheme: str) -> dict:
    base = scenario_to_dict(load_scenario("configs/paper.yaml"))
    side = int(np.ceil(np.sqrt(n_uav)))
    g = np.linspace(-1200, 1200, side)
    pts = [[float(x), float(y)] for x in g for y in g][:n_uav]
    base["name"] = f"scale{n_uav}"
    base["slots"] = slots
    base["geometry"]["hovering_points_m"] = pts
    base["geometry"]["ue_count"] = 100
    base["geometry"]["ue_square_side_m"] = 2000
    base["scheme"]["name"] = scheme
    base["sil"]["vehicles_per_process"] = per_process
    base["sil"]["lockstep_timeout_s"] = 60
    return base


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--uavs", type=int, default=200)
    ap.add_argument("--per-process", type=int, default=50)
    ap.add_argument("--slots", type=int, default=30)
    ap.add_argument("--scheme", default="proposed")
    a = ap.parse_args()
    data = scenario(a.uavs, a.per_process, a.slots, a.scheme)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "scale.yaml"
        cfg.write_text(yaml.safe_dump(data))
        t = time.perf_counter()
        m = run_sil(str(cfg), scenario_from_dict(data), realtime=True, out=str(Path(tmp) / "run"))
        wall = time.perf_counter() - t
    s = m["sil"]
    failsafes = sum(v.get("failsafe", 0) for v in s["vehicles"].values())
    print(json.dumps({"uavs": a.uavs, "per_process": a.per_process, "slots": a.slots,
                      "scheme": a.scheme, "wall_s": round(wall, 1),
                      "deadline_misses": s["deadline_misses"],
                      "cc_compute_ms_median": round(s["cc_compute_ms_median"], 3),
                      "cc_compute_ms_p99": round(s["cc_compute_ms_p99"], 3),
                      "vehicle_failsafes": failsafes, "schedules": m["schedules"],
                      "successes": m["successes"]}))


if __name__ == "__main__":
    main()

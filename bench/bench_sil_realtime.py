"""SIL in real time at scale: N_A vehicles (several per process), 1 s slots, deadlines.

    python bench/bench_sil_realtime.py [--uavs 200] [--per-process 50] [--slots 30] [--scheme proposed]
        [--rate 10] [--telemetry S] [--deadline 0.5] [--keep DIR]

Report parts on time = parts the radio judged in their slot (delivered or lost to the channel)
minus those the CC got after it had closed the slot, over all scheduled parts (3 per sensing):
a late part is missed work. Memory: resident set of the vehicle processes at mid-run.

Builds a scenario with N_A hovering points on a grid inside the beacon circle and 100 UEs,
runs `scc sil --realtime`, and prints the CC's per-slot compute time (median, p99), the missed
slot deadlines and the vehicles' failsafe entries.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.sil.launch import run_sil


def scenario(n_uav: int, per_process: int, slots: int, scheme: str, rate_hz: float,
             telemetry_s: float | None, deadline: float = 0.5) -> dict:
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
    base["sil"]["command_rate_hz"] = rate_hz
    base["sil"]["report_deadline_fraction"] = deadline
    base["sil"]["mission_telemetry_interval_s"] = telemetry_s
    base["sil"]["lockstep_timeout_s"] = 60
    return base


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--uavs", type=int, default=200)
    ap.add_argument("--per-process", type=int, default=50)
    ap.add_argument("--slots", type=int, default=30)
    ap.add_argument("--scheme", default="proposed")
    ap.add_argument("--rate", type=float, default=10.0, help="sil.command_rate_hz (setpoints per second)")
    ap.add_argument("--telemetry", type=float, default=None, metavar="S",
                    help="sil.mission_telemetry_interval_s (default: the autopilot's 1 Hz streams)")
    ap.add_argument("--deadline", type=float, default=0.5, metavar="F",
                    help="sil.report_deadline_fraction (of the slot)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the run (logs, records) in DIR")
    a = ap.parse_args()
    data = scenario(a.uavs, a.per_process, a.slots, a.scheme, a.rate, a.telemetry, a.deadline)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "scale.yaml"
        cfg.write_text(yaml.safe_dump(data))
        out = Path(a.keep) if a.keep else Path(tmp) / "run"
        rss: dict = {}
        sampler = threading.Thread(target=sample_rss, args=(out, a.slots // 2, rss), daemon=True)
        sampler.start()
        t = time.perf_counter()
        m = run_sil(str(cfg), scenario_from_dict(data), realtime=True, out=str(out), allow_lost=True)
        wall = time.perf_counter() - t
    s = m["sil"]
    failsafes = sum(v.get("failsafe", 0) for v in s["vehicles"].values())
    link, rej = s["link"], s["rejected"]
    scheduled_parts = 3 * int(m["schedules"])
    judged = sum(v for k, v in link.items() if k.startswith("sense_") and k != "sense_dropped_late"
                 and k not in ("sense_dropped_unscheduled", "sense_dropped_early", "sense_dropped_malformed"))
    late = link.get("sense_dropped_late", 0) + rej.get("report_parts_late", 0)
    on_time = (judged - rej.get("report_parts_late", 0)) / scheduled_parts if scheduled_parts else None
    print(json.dumps({"uavs": a.uavs, "per_process": a.per_process, "slots": a.slots,
                      "scheme": a.scheme, "command_rate_hz": a.rate,
                      "mission_telemetry_interval_s": a.telemetry,
                      "report_deadline_fraction": a.deadline, "wall_s": round(wall, 1),
                      "deadline_misses": s["deadline_misses"],
                      "cc_compute_ms_median": round(s["cc_compute_ms_median"], 3),
                      "cc_compute_ms_p99": round(s["cc_compute_ms_p99"], 3),
                      "reports_in_ms": s.get("reports_in_ms"), "u_ready_ms": s.get("u_ready_ms"),
                      "vehicle_failsafes": failsafes, "schedules": m["schedules"],
                      "successes": m["successes"], "report_parts_scheduled": scheduled_parts,
                      "report_parts_late": late,
                      "report_parts_on_time": None if on_time is None else round(on_time, 4),
                      "rss_mb_per_vehicle": (round(rss["vehicle_mb"] / a.uavs, 2)
                                             if "vehicle_mb" in rss else None),
                      "rss_mb_total": rss.get("total_mb")}))


def sample_rss(out: Path, after_slots: int, into: dict) -> None:
    """Mid-run: the resident memory of every process of the run (PIDs from processes.json)."""
    deadline = time.monotonic() + 900
    while time.monotonic() < deadline:
        try:
            if len((out / "slots.jsonl").read_text().splitlines()) >= after_slots:
                break
        except OSError:
            pass
        time.sleep(0.5)
    pids = json.loads((out / "processes.json").read_text())
    total = vehicles = 0.0
    for name, pid in pids.items():
        try:
            kb = next(int(ln.split()[1]) for ln in Path(f"/proc/{pid}/status").read_text().splitlines()
                      if ln.startswith("VmRSS:"))
        except (OSError, StopIteration):
            continue
        total += kb / 1024
        if name.startswith("uav-"):
            vehicles += kb / 1024
    n = sum(1 for name in pids if name.startswith("uav-"))
    into["total_mb"] = round(total, 1)
    into["vehicle_processes"] = n
    into["vehicle_mb"] = round(vehicles, 1)


if __name__ == "__main__":
    main()

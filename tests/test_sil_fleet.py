"""The CC watches its fleet: a vehicle whose command link goes silent falls into its setpoint-
loss failsafe (as ArduCopter / PX4 do), the CC notices it in the vehicle's HEARTBEAT, re-engages
it once the link is back, and counts it; a vehicle that stays out of control is reported lost
and `scc sil` exits 3 (0 with --allow-lost), with metrics.json written either way."""
from __future__ import annotations

import json
import subprocess
import sys

from scc.sil.launch import free_port, run_sil
from tests.conftest import ROOT, grouped_config
from tests.test_reliability import operator
from tests.test_sil_endpoints import write_secrets


def fault_at(router: str, secrets: str, slot: int, command: dict):
    """An operator that puts ``command`` on the fault key once the run reaches ``slot``."""
    return operator(router, secrets, [(slot, command)])


def test_failsafe_is_noticed_and_the_vehicle_re_engaged(tmp_path):
    cfg, sc = grouped_config(tmp_path)
    router = f"tcp/127.0.0.1:{free_port()}"
    secrets = write_secrets(cfg, router, tmp_path / "secrets")
    op = fault_at(router, secrets, 3, {"block_commands": {"uav": 4, "slots": 8}})
    # 45 slots: lockstep runs ~100 slots/s, so the operator's command (put when it sees slot 3)
    # may reach the radio many slots later; the block, the failsafe and the re-engagement must
    # still fit before the end of the run
    m = run_sil(str(cfg), sc, slots=45, out=str(tmp_path / "run"),
                router=router, secrets=secrets)
    op.join(timeout=10)
    fleet = m["sil"]["fleet"]
    v4 = fleet["per_vehicle"]["4"]
    assert v4["failsafes"] == 1 and v4["reengagements"] == 1 and v4["losses"] == 0
    # the block covers the rest of the slot the fault lands in and 8 more (until = slot + 8):
    # the failsafe after failsafe_timeout_s (3 s), then out of control until the CC's mode
    # command crosses again and the next HEARTBEAT shows GUIDED (sim time): 8 + 1 - 3 + 2 slots
    # at most, 9 s; where in its slot the operator's fault lands moves it by one
    assert sc.sil.failsafe_timeout_s < 8 and 2.0 <= v4["out_of_control_s"] <= 9.0
    assert v4["phase"] == "ready"
    assert {v["mode"] for v in fleet["per_vehicle"].values()} == {"LOITER"}   # held at the end
    others = [v for j, v in fleet["per_vehicle"].items() if j != "4"]
    assert all(v["failsafes"] == v["reengagements"] == 0 for v in others)
    assert m["sil"]["link"]["command_dropped_blocked"] > 0
    assert m["sil"]["vehicles"]["4"].get("failsafe", 0) == 1    # the autopilot's own count


def test_a_vehicle_left_out_of_control_is_lost_and_the_run_exits_3(tmp_path):
    router = f"tcp/127.0.0.1:{free_port()}"
    cfg, _ = grouped_config(tmp_path)
    secrets = write_secrets(cfg, router, tmp_path / "secrets")
    fault_at(router, secrets, 2, {"block_commands": {"uav": 6, "slots": 1000}})
    out = tmp_path / "run"
    # 30 slots: the failsafe 3 s after the block, the loss 4 s out of control later, with room
    # for the operator's command landing a few slots after it saw slot 2
    p = subprocess.run([sys.executable, "-m", "scc.cli", "sil", str(cfg), "--slots", "30",
                        "--out", str(out), "--json", "--secrets", secrets,
                        "--set", f"sil.router_listen={router}", "--set", "sil.vehicle_lost_s=4"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 3, p.stderr
    assert "1 vehicle(s) lost" in p.stderr and "Traceback" not in p.stderr
    assert "warning" not in p.stderr and (out / "run.png").stat().st_size > 0   # its picture too
    m = json.loads(p.stdout)
    assert m == json.loads((out / "metrics.json").read_text())
    v6 = m["sil"]["fleet"]["per_vehicle"]["6"]
    assert v6["losses"] == 1 and v6["phase"] == "reengaging" and m["sil"]["fleet"]["vehicles_lost"] == 1

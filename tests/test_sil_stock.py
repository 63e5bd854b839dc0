"""Stock autopilots in the SIL: vehicles that speak only what ArduCopter / PX4 speak (the
standalone vehicle, no project-specific message; their ranging payload runs apart) take UAV_A
3, 5 and 7's places in a real-time run of paper.yaml, over every kind of endpoint (the bridge
on udpin, tcp and udpout), while a ground station on the CC's --gcs output sees the fleet."""
from __future__ import annotations

import socket
import subprocess
import sys
import threading

import yaml
from pymavlink import mavutil

from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.sil.launch import free_port, run_sil
from tests.conftest import CONFIGS, ROOT
from tests.test_sil_endpoints import free_udp_port, write_secrets

SLOTS = 10


class GroundStation:
    """A pymavlink listener on the --gcs port, recording every system's HEARTBEATs."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
        self.heartbeats: dict[int, set[str]] = {}
        self.positions: set[int] = set()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT":
                name = "GCS" if msg.type == mavutil.mavlink.MAV_TYPE_GCS else mavutil.mode_string_v10(msg)
                self.heartbeats.setdefault(msg.get_srcSystem(), set()).add(name)
            elif msg.get_type() == "GLOBAL_POSITION_INT":
                self.positions.add(msg.get_srcSystem())

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)
        self.conn.close()


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_stock_autopilots_fly_the_mission_and_a_gcs_sees_the_fleet(tmp_path):
    p3, p5, p7, gcs_port = free_udp_port(), free_tcp_port(), free_udp_port(), free_udp_port()
    base = scenario_to_dict(load_scenario(CONFIGS / "paper.yaml"))
    base["sil"]["vehicles"] = [
        {"uav": 3, "mavlink": f"udpin:127.0.0.1:{p3}"},          # the vehicle sends first
        {"uav": 5, "mavlink": f"tcp:127.0.0.1:{p5}"},            # the vehicle listens (tcpin)
        {"uav": 7, "mavlink": f"udpout:127.0.0.1:{p7}"},         # the bridge sends first
    ]
    sc = scenario_from_dict(base)
    cfg = tmp_path / "stock.yaml"
    cfg.write_text(yaml.safe_dump(base))
    router = f"tcp/127.0.0.1:{free_port()}"
    secrets = write_secrets(cfg, router, tmp_path / "secrets")
    keys = f"{secrets}/mavlink-keys.json"           # the passphrases, as installed on the autopilots
    autopilots = [
        subprocess.Popen([sys.executable, "-m", "uav_sim", "--config", str(cfg), "--uav", str(uav),
                          "--mavlink", url, "--realtime", "--key-file", keys, *flavour],
                         cwd=ROOT, stderr=subprocess.PIPE, text=True)
        for uav, url, flavour in ((3, f"udpout:127.0.0.1:{p3}", ()),
                                  (5, f"tcpin:127.0.0.1:{p5}", ("--autopilot", "px4")),
                                  (7, f"udpin:127.0.0.1:{p7}", ()))]
    gcs = GroundStation(gcs_port)
    try:
        m = run_sil(str(cfg), sc, slots=SLOTS, realtime=True, out=str(tmp_path / "run"),
                    router=router, secrets=secrets, gcs=f"udpout:127.0.0.1:{gcs_port}")
    finally:
        gcs.stop()
        for p in autopilots:
            p.terminate()
        for p in autopilots:
            p.wait(timeout=10)
    fleet = m["sil"]["fleet"]
    assert fleet["vehicles_lost"] == 0 and fleet["failsafes"] == 0
    per = fleet["per_vehicle"]
    assert [per[str(j)]["autopilot"] for j in (3, 5, 7)] == ["ardupilot", "px4", "ardupilot"]
    assert all(per[str(j)]["phase"] == "ready" for j in range(1, 9))
    # the payload apart from the stock autopilot ranged on that SITL's ground truth
    for j in (3, 5, 7):
        assert m["per_uav"][j - 1]["successes"] > 0, j
    assert m["sil"]["mode"] == "realtime" and m["sil"]["deadline_misses"] == 0
    # the GCS saw every vehicle by its system id, flying in its flavour's modes, and the CC
    assert set(range(1, 9)) <= set(gcs.heartbeats) and gcs.heartbeats[255] == {"GCS"}
    assert "OFFBOARD" in gcs.heartbeats[5] and "GUIDED" in gcs.heartbeats[3]
    assert set(range(1, 9)) <= gcs.positions
    assert m["sil"]["gcs"]["to_gcs"] > 0

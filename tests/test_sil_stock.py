"""Stock autopilots in the SIL: vehicles that speak only what ArduCopter / PX4 speak (the
standalone vehicle, no project-specific message; their ranging payload runs apart) take UAV_A
3, 5 and 7's places in a real-time run of paper.yaml, over every kind of endpoint (the bridge
on udpin, tcp and udpout), while a ground station on the CC's --gcs output sees the fleet, its
telemetry signed with the run's ground-station key (``secrets/gcs-passphrase``), and commands a
vehicle with that key: signed, answered; unsigned, refused at the CC and counted."""
from __future__ import annotations

import socket
import subprocess
import sys
import threading

import yaml
from pymavlink import mavutil

from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.mavlink import commands
from scc.mavlink.node import Node
from scc.mavlink.signing import key_of
from scc.sil.launch import free_port, run_sil
from tests.conftest import CONFIGS, ROOT
from tests.test_sil_endpoints import free_udp_port, write_secrets

SLOTS = 10


COMMANDED = 1                                   # a simulated vehicle: it lets in system 255 only


class GroundStation:
    """A pymavlink listener on the --gcs port (MAVProxy's ids, 255/230) holding the ground-station
    key: it records every system's HEARTBEATs (accepting only validly signed frames) and, on
    UAV_A COMMANDED's first one, asks it for AUTOPILOT_VERSION unsigned, then signed."""

    def __init__(self, port: int, key: bytes) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=230)
        self.conn.setup_signing(key, sign_outgoing=False)
        self.signed, self.unsigned = Node(255, 230), Node(255, 230)
        self.signed.sign(key)
        self.acks: list[tuple[int, int]] = []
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
                if msg.get_srcSystem() == COMMANDED and COMMANDED not in self.heartbeats:
                    for node in (self.unsigned, self.signed):
                        commands.send_request_message(node.mav, COMMANDED, 148)
                        self.conn.write(node.take_bytes())
                name = "GCS" if msg.type == mavutil.mavlink.MAV_TYPE_GCS else mavutil.mode_string_v10(msg)
                self.heartbeats.setdefault(msg.get_srcSystem(), set()).add(name)
            elif msg.get_type() == "COMMAND_ACK" and msg.target_component == 230:   # ours, not the CC's
                self.acks.append((msg.command, msg.result))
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
    base["geometry"]["altitude_m"] = 10.0     # a real-time take-off to 10 m, not 50: 25 s less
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
    gcs = GroundStation(gcs_port, key_of((tmp_path / "secrets" / "gcs-passphrase").read_text().strip()))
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
    # commanding with the ground-station key: the signed request answered, the unsigned one not
    assert gcs.acks == [(512, 0)] and gcs.conn.mav.signing.badsig_count == 0
    assert m["sil"]["gcs"]["from_gcs_unsigned"] == 1
    assert not {r: n for r, n in m["sil"]["vehicles"][str(COMMANDED)].items()
                if r in ("unsigned", "bad_signature", "replayed", "wrong_sysid") and n}

"""Real autopilot endpoints and bad input in a running SIL."""
import json
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest
import yaml

from scc import engine
from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.mavlink import ids, setpoints
from scc.mavlink.node import Node
from scc.bus import protocol
from scc.bus import lockstep
from scc.bus.keys import Keys
from scc.sil.launch import free_port, operator_endpoint, run_sil
from scc.bus.session import Bus
from tests.conftest import CONFIGS, ROOT, grouped_config
from tests.test_mavlink import craft_v2_frame, parse, sent

SLOTS = 40


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_secrets(cfg, router: str, out) -> str:
    """The run's secrets written beforehand (python -m scc.sil.secrets), to hand to processes
    the test starts itself; the run then uses them (--secrets)."""
    subprocess.run([sys.executable, "-m", "scc.sil.secrets", "--config", str(cfg), "--out", str(out),
                    "--listen", router], cwd=ROOT, check=True, capture_output=True)
    return str(out)


def paper_run_in_background(tmp_path, insecure: bool = False):
    """Start a lockstep SIL run of paper.yaml in a thread; return it and an operator's bus on
    its router (secured runs: with the operator's credentials)."""
    cfg, sc = grouped_config(tmp_path)
    router = f"tcp/127.0.0.1:{free_port()}"
    secrets = None if insecure else write_secrets(cfg, router, tmp_path / "secrets")
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(
        run_sil(str(cfg), sc, slots=SLOTS, out=str(tmp_path / "run"), router=router,
                insecure=insecure, secrets=secrets)))
    runner.start()
    endpoint = operator_endpoint(tmp_path / "secrets", router)
    return sc, runner, result, Bus.connect(endpoint, timeout_s=60)


def test_udp_vehicle_through_the_bridge(tmp_path):
    """UAV_A 3 runs as an external autopilot would: its own process, MAVLink over UDP; the
    link emulator bridges it. The run still reproduces the batch engine exactly."""
    port = free_udp_port()
    base = scenario_to_dict(load_scenario(CONFIGS / "paper.yaml"))
    base["sil"]["vehicles"] = [{"uav": 3, "mavlink": f"udpin:127.0.0.1:{port}", "clock": "sil"}]
    sc = scenario_from_dict(base)
    cfg = tmp_path / "udp.yaml"
    cfg.write_text(yaml.safe_dump(base))
    router = f"tcp/127.0.0.1:{free_port()}"
    secrets = write_secrets(cfg, router, tmp_path / "secrets")
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "uav_sim", "--config", str(cfg), "--uav", "3", "--connect", router,
         "--mavlink", f"udpout:127.0.0.1:{port}", "--zenoh-config", f"{secrets}/zenoh-uav-3.json5",
         "--key-file", f"{secrets}/mavlink-uav-3.json"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        sil = run_sil(str(cfg), sc, slots=SLOTS, out=str(tmp_path / "run"), router=router,
                      secrets=secrets)
        assert vehicle.wait(timeout=30) == 0
    finally:
        vehicle.kill()
    batch = engine.run(sc, slots=SLOTS, traces=True)
    tr = np.load(tmp_path / "run" / "traces.npz")
    np.testing.assert_array_equal(tr["phi"], batch.traces["phi"])
    np.testing.assert_array_equal(tr["success"], batch.traces["success"])
    assert sil["service_failure_rate"] == batch.metrics["service_failure_rate"]
    assert sil["per_uav"][2]["successes"] == batch.metrics["per_uav"][2]["successes"] > 0


def test_bad_input_is_dropped_counted_and_harmless(tmp_path):
    """Bad CRC, unknown message id, wrong system id, NaN/inf/over-limit accelerations to a
    vehicle; duplicated and late report parts to the CC: all dropped or denied, counted,
    no process crashes, and the run is still exactly the batch run. (Insecure run: with access
    control on, the router refuses these puts before anyone sees them, tests/test_access.py.)"""
    sc, runner, result, bus = paper_run_in_background(tmp_path, insecure=True)
    keys = Keys()
    clock = bus.subscribe_queue(keys.clock())
    to_uav1 = bus.subscribe_queue(keys.clock_air())                # what UAV_A 1 receives, in order
    bus.subscribe_queue(keys.uav_rx(1), to_uav1)
    parts = bus.subscribe_queue(keys.uav_sense_all())
    cc = Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)
    good = sent(cc, setpoints.send_accel_target, 2, 0, 0.1, 0.1)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = craft_v2_frame(60000, b"\x01\x02\x03\x04", crc_extra=0)
    stranger = Node(77, 1)                           # not the CC's system id
    injected = {
        "bad_crc": bytes(bad_crc), "unknown_id": bytes(unknown),
        "wrong_sysid": sent(stranger, setpoints.send_accel_target, 2, 0, 0.1, 0.1),
        "nan": sent(cc, setpoints.send_accel_target, 2, 0, float("nan"), 0.0),
        "inf": sent(cc, setpoints.send_accel_target, 2, 0, float("inf"), 0.0),
        "over": sent(cc, setpoints.send_accel_target, 2, 0, 1e6, 0.0),
    }
    try:
        while lockstep.decode_clock(clock.get(timeout=120)[1], "clock", 65535).slot < 3:
            pass
        for frame in injected.values():
            bus.put(keys.uav_rx(2), frame)
        replayed = 0
        while replayed < 6:                                  # duplicates / late parts to the CC
            key, data, _ = parts.get(timeout=120)
            j = keys.parse_uav_key(key)[0]
            blob = b"".join(part for _, part in protocol.ReportParts.decode(data, key).parts)
            bus.put(keys.cc_rx(), protocol.LinkBundle(((j, blob, None),)).encode())
            bus.put(keys.cc_rx(), protocol.LinkBundle(((j, blob, None), (j, blob, None))).encode())
            replayed += 1
        runner.join(timeout=300)
    finally:
        bus.close()
    assert result, "the SIL run did not finish"
    v2 = result["sil"]["vehicles"]["2"]
    assert v2.get("bad_crc", 0) >= 1 and v2.get("unknown_id", 0) >= 1
    assert v2.get("wrong_sysid", 0) >= 1
    assert v2.get("non_finite", 0) >= 2 and v2.get("over_limit", 0) >= 1
    rejected = result["sil"]["rejected"]
    assert rejected.get("report_duplicate", 0) + rejected.get("report_late", 0) >= 6
    assert rejected.get("statustext", 0) >= 3               # denials were explained
    batch = engine.run(sc, slots=SLOTS, traces=True)
    tr = np.load(tmp_path / "run" / "traces.npz")
    np.testing.assert_array_equal(tr["phi"], batch.traces["phi"])
    np.testing.assert_array_equal(tr["success"], batch.traces["success"])
    lines = (tmp_path / "run" / "slots.jsonl").read_text().splitlines()
    assert [json.loads(x)["slot"] for x in lines] == list(range(SLOTS))
    # issue 18, item 5: in lockstep the CC's HEARTBEAT is 1 Hz in sim time (docs/sil.md, "Time"),
    # measured from the frames UAV_A 1 received, each at its last tick's sim time (before: on
    # the wall clock, about one per 40 sim seconds in a run this fast)
    beats = cc_heartbeat_sim_times(to_uav1, sc)
    gaps = np.diff(beats)
    assert len(beats) >= SLOTS and np.all(np.abs(gaps - 1.0) <= 0.1 + 1e-9), gaps
    assert (len(beats) - 1) / (beats[-1] - beats[0]) == pytest.approx(1.0, abs=0.01)


def cc_heartbeat_sim_times(received, sc) -> list[float]:
    """The sim times at which the CC's HEARTBEATs reached a vehicle: ``received`` holds its
    clock/air ticks and uav/j/rx samples in arrival order (one publisher, the radio: FIFO); a
    flight-phase tick (-1, n) is at n * dt / subs, a mission tick (t, s) after the phase's N
    ticks at N * dt / subs + (t + s / subs) * dt, a slot's steps carry its sub-ticks."""
    dt, subs = sc.dynamics.slot_s, protocol.subticks(sc.sil.command_rate_hz, sc.dynamics.slot_s)
    flight_ticks, now, times = 0, 0.0, []

    def at(slot: int, sub: int) -> float:
        return flight_ticks * dt / subs + (slot + sub / subs) * dt

    def take(frames: bytes) -> None:
        times.extend(now for m in parse(frames) if m.get_type() == "HEARTBEAT"
                     and m.get_srcSystem() == ids.CC_SYSTEM_ID)
    while True:
        try:
            key, data, attachment = received.get_nowait()
        except Exception:                                   # queue.Empty: all taken
            return times
        if key.endswith("/rx") and attachment == lockstep.STEPS_ATTACHMENT:
            steps = lockstep.VehicleSteps.decode(data, key)
            for item in steps.items:
                if isinstance(item, int):
                    now = at(steps.slot, item)
                else:
                    take(item)
        elif key.endswith("/rx"):
            take(data)
        else:
            tick = lockstep.decode_clock(data, key, sc.n_uav)
            if tick.slot < 0:
                flight_ticks, now = tick.sub + 1, tick.sub * dt / subs
            else:
                now = at(tick.slot, tick.sub)


def test_run_time_fault_blocks_a_uav(tmp_path):
    """A fault command on the control key blocks UAV_A 2's sensing links from then on: its
    reports are dropped as blocked, counted, and the CC keeps scheduling it (eq. 50-51)."""
    sc, runner, result, bus = paper_run_in_background(tmp_path)
    keys = Keys()
    clock = bus.subscribe_queue(keys.clock())
    try:
        while lockstep.decode_clock(clock.get(timeout=120)[1], "clock", 65535).slot < 2:
            pass
        bus.put_json(keys.link_control(), {"block": {"uav": 2, "slots": 1000}})
        bus.put_json(keys.link_control(), {"block": {"uav": 99}})          # bad: counted, ignored
        runner.join(timeout=300)
    finally:
        bus.close()
    assert result
    tr = np.load(tmp_path / "run" / "traces.npz")
    assert tr["phi"][5:, 1].sum() > 0 and not tr["success"][5:, 1].any()
    link = result["sil"]["link"]
    assert link["sense_dropped_blocked"] >= 3 * tr["phi"][5:, 1].sum()
    assert link["bad_input"] >= 1 and link["control_applied"] >= 1

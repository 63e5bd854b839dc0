"""`scc sil` as a user runs it: real time, a child dying, Ctrl-C."""
import json
import os
import signal
import subprocess
import sys
import time

from pymavlink import mavutil

from tests.conftest import ROOT


def start(*args, out):
    return subprocess.Popen([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml",
                             "--out", str(out), *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-f", "-g", str(pid), "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def wait_for_slots(out, n, timeout=120):
    path = out / "slots.jsonl"
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists() and len(path.read_text().splitlines()) >= n:
            return
        time.sleep(0.2)
    raise AssertionError(f"fewer than {n} slots recorded")


def test_realtime_run_streams_setpoints_and_meets_deadlines(tmp_path):
    p = start("--realtime", "--slots", "6", "--json", "--set", "sil.command_rate_hz=4", out=tmp_path)
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    m = json.loads(out)
    assert m["sil"]["mode"] == "realtime" and m["sil"]["deadline_misses"] == 0
    assert m["sil"]["cc_compute_ms_p99"] < 500
    log = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    stamps = []
    while (msg := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
        if msg.target_system == 1:
            stamps.append(msg._timestamp)
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate >= 2.0, rate                       # a real autopilot stays in offboard/guided
    assert m["sil"]["vehicles"]["1"].get("failsafe", 0) == 0


def test_a_dying_vehicle_stops_the_run_with_its_name(tmp_path):
    p = start("--slots", "400", out=tmp_path)
    try:
        wait_for_slots(tmp_path, 5)
        victim = subprocess.run(["pgrep", "-f", "uav_sim.*--uav 3 "], capture_output=True, text=True)
        if not victim.stdout.strip():
            victim = subprocess.run(["pgrep", "-f", "uav_sim.*--uav 3"], capture_output=True, text=True)
        os.kill(int(victim.stdout.split()[0]), signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 1
    assert "uav-3" in err and "Traceback" not in err
    lines = (tmp_path / "slots.jsonl").read_text().splitlines()
    assert len(lines) >= 5 and all(json.loads(x)["slot"] == i for i, x in enumerate(lines))
    log = mavutil.mavlink_connection(str(tmp_path / "cc.tlog"))
    n = 0
    while log.recv_match() is not None:
        n += 1
    assert n > 100                                  # the telemetry log written so far is valid
    assert not subprocess.run(["pgrep", "-f", f"--out {tmp_path}"], capture_output=True).stdout


def test_ctrl_c_stops_every_process(tmp_path):
    p = start("--slots", "400", out=tmp_path)
    try:
        wait_for_slots(tmp_path, 3)
        os.kill(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    time.sleep(0.5)
    assert not subprocess.run(["pgrep", "-f", f"--out {tmp_path}"], capture_output=True).stdout
    lines = (tmp_path / "slots.jsonl").read_text().splitlines()
    assert all(json.loads(x) for x in lines)

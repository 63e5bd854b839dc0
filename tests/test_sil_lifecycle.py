"""`scc sil` as a user runs it: real time, a child dying, Ctrl-C."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.conftest import ROOT


def start(*args, out):
    return subprocess.Popen([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml",
                             "--out", str(out), *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _stat(pid: int) -> list[str]:
    """/proc/<pid>/stat fields after the command name (state is [0], ppid [1], starttime [19])."""
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().rsplit(")", 1)[1].split()


def run_pids(out, launcher: subprocess.Popen) -> dict[str, tuple[int, str]]:
    """The services' PIDs that the launcher we started recorded (processes.json), each checked
    to be a child of that launcher or of its fork server (itself the launcher's child, which
    then is in the result as "forkserver"), with its start time (to tell it from a reused PID);
    each shows its own command line (``ps``), not the fork server's."""
    pids = json.loads((out / "processes.json").read_text())
    found = {}
    for name, pid in pids.items():
        fields = _stat(pid)
        parent = int(fields[1])
        if parent != launcher.pid:
            assert int(_stat(parent)[1]) == launcher.pid, name
            assert "scc.sil.forkserver" in _cmdline(parent), name
            found["forkserver"] = (parent, _stat(parent)[19])
        argv = _cmdline(pid)
        assert argv[1] == "-m" and argv[2] in ("link_emulator.router", "link_emulator", "uav_sim",
                                               "ue_sim", "cc"), (name, argv)
        found[name] = (pid, fields[19])
    return found


def _cmdline(pid: int) -> list[str]:
    """The command line of process `pid` as ``ps`` shows it (split at spaces)."""
    with open(f"/proc/{pid}/cmdline") as fh:
        return fh.read().replace("\0", " ").split()


def alive(pid_start: tuple[int, str]) -> bool:
    """Is this very process (PID and start time) still running (and not a zombie)?"""
    pid, start = pid_start
    try:
        fields = _stat(pid)
    except FileNotFoundError:
        return False
    return fields[19] == start and fields[0] != "Z"


def wait_for_slots(out, n, timeout=120):
    path = out / "slots.jsonl"
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists() and len(path.read_text().splitlines()) >= n:
            return
        time.sleep(0.2)
    raise AssertionError(f"fewer than {n} slots recorded")


def test_realtime_run_streams_setpoints_and_meets_deadlines(tmp_path):
    p = start("--realtime", "--slots", "6", "--json", "--set", "sil.command_rate_hz=4",
              "--set", "geometry.altitude_m=10", out=tmp_path)      # a 10 m take-off: 20 s less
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
    # issue 18, item 5: the CC's HEARTBEAT at 1 Hz (wall) on every link, from connect to the end
    # (the flight phase's arming and take-off, streamed no setpoint, included; it was 0.55 Hz
    # with 2.1 s gaps); at 4 Hz setpoints it rides a round up to 0.25 s after its second
    beats = gcs_heartbeats_by_link(tmp_path / "cc.tlog")
    assert sorted(beats) == list(range(1, 9))
    for link, times in beats.items():
        gaps = np.diff(times)
        assert len(times) >= 12 and (len(times) - 1) / (times[-1] - times[0]) == pytest.approx(1.0, abs=0.03)
        assert gaps.max() < 1.0 + 0.25 + 0.1 and gaps.min() > 1.0 - 0.25 - 0.1, (link, gaps)


def gcs_heartbeats_by_link(tlog) -> dict[int, list[float]]:
    """The wall times of the HEARTBEATs the CC (system 255) sent, per link: a signed frame names
    its link in the signature (link id = UAV_A j, scc/mavlink/signing.py), 13 bytes from its end."""
    log = mavutil.mavlink_connection(str(tlog))
    beats: dict[int, list[float]] = {}
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        buf = msg.get_msgbuf()
        if msg.get_srcSystem() == 255 and buf[2] & mavlink2.MAVLINK_IFLAG_SIGNED:
            beats.setdefault(buf[-13], []).append(msg._timestamp)
    return beats


def test_a_dying_vehicle_stops_the_run_with_its_name(tmp_path):
    p = start("--slots", "400", out=tmp_path)
    try:
        wait_for_slots(tmp_path, 5)
        pids = run_pids(tmp_path, p)
        os.kill(pids["uav-3"][0], signal.SIGKILL)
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
    assert not [name for name, pid in pids.items() if alive(pid)]


def test_ctrl_c_stops_every_process(tmp_path):
    p = start("--slots", "400", out=tmp_path)
    try:
        wait_for_slots(tmp_path, 3)
        pids = run_pids(tmp_path, p)
        os.kill(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    time.sleep(0.5)
    assert not [name for name, pid in pids.items() if alive(pid)]
    lines = (tmp_path / "slots.jsonl").read_text().splitlines()
    assert all(json.loads(x) for x in lines)


def test_a_second_run_into_a_live_runs_out_is_refused_and_the_first_goes_on(tmp_path):
    """Issue 18, item 7: the launcher holds --out for its run's life; a second scc sil into it
    (even with --force) exits 2 in one line instead of rewriting the first run's secrets and
    records under its processes; an --out that cannot be made is exit 2 in one line too."""
    out = tmp_path / "run"
    first = start("--slots", "300", "--set", "sil.vehicles_per_process=8", out=out)  # 1 process
    try:
        wait_for_slots(out, 1)
        second = subprocess.run([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml",
                                 "--out", str(out), "--force", "--slots", "5"], cwd=ROOT,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "in use by another scc sil" in lines[0]
        assert f"pid {first.pid}" in lines[0]
        _, err = first.communicate(timeout=300)
        assert first.returncode == 0, err
        assert len((out / "slots.jsonl").read_text().splitlines()) == 300
    finally:
        if first.poll() is None:
            os.killpg(first.pid, signal.SIGKILL)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    bad = subprocess.run([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml",
                          "--out", str(blocker / "run"), "--slots", "5"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and str(blocker / "run") in bad.stderr

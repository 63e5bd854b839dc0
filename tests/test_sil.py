"""The SIL system end to end: real OS processes, a real Zenoh router, real MAVLink frames.

In lockstep, a run reproduces `scc sim` with the same seed exactly: schedule, sensing outcomes,
summary metrics (MSE values to 1e-9)."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from scc import engine
from scc.config import load_scenario
from scc.sil.launch import run_sil
from tests.conftest import CONFIGS, grouped_config

SLOTS = 120


def assert_same_metrics(batch: dict, sil: dict) -> None:
    for key, value in batch.items():
        other = sil[key]
        if key == "per_uav":
            for a, b in zip(value, other):
                assert a == pytest.approx(b, rel=1e-9, abs=1e-9)
        elif isinstance(value, float):
            assert other == pytest.approx(value, rel=1e-9, abs=1e-9), key
        elif isinstance(value, list):
            assert other == pytest.approx(value, rel=1e-9, abs=1e-9), key
        else:
            assert other == value, key


@pytest.mark.parametrize("name", ["paper", "low_success", "link_blocking"])
def test_lockstep_sil_reproduces_batch(tmp_path, name):
    # the paper's run as `scc sil` runs it (a process per vehicle), the others four to a process;
    # link_blocking's over TLS (sil.tls: on; docs/sil.md, "Security"); low_success's processes
    # each start their own interpreter (--no-fork), the others are forked by the fork server
    tls, fork = name == "link_blocking", name != "low_success"
    path, sc = ((CONFIGS / "paper.yaml", load_scenario(CONFIGS / "paper.yaml")) if name == "paper"
                else grouped_config(tmp_path, name, sil={"tls": {"mode": "on"}} if tls else None))
    sil = run_sil(str(path), sc, slots=SLOTS, out=str(tmp_path / "run"), fork=fork)
    assert (tmp_path / "run" / "logs" / "forkserver.log").exists() == fork
    batch = engine.run(sc, slots=SLOTS, traces=True)
    tr = np.load(tmp_path / "run" / "traces.npz")
    np.testing.assert_array_equal(tr["phi"], batch.traces["phi"])
    np.testing.assert_array_equal(tr["success"], batch.traces["success"])
    np.testing.assert_allclose(tr["exp_mse"], batch.traces["exp_mse"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr["ils_err"], batch.traces["ils_err"], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(tr["pos_err"], batch.traces["pos_err"])   # the evaluator's truth
    assert_same_metrics(batch.metrics.data, sil)
    assert sil["sil"]["mode"] == "lockstep"
    router_log = (tmp_path / "run" / "logs" / "router.log").read_text()
    assert ("listening on tls/127.0.0.1:" in router_log) == tls, router_log   # its only listener
    link = sil["sil"]["link"]
    dropped = sum(v for k, v in link.items() if k.startswith("sense_dropped_"))
    assert link["sense_delivered"] + dropped == 3 * sil["schedules"]   # every part accounted for
    assert link["sense_delivered"] >= 3 * sil["successes"]
    if name == "link_blocking":
        assert link["sense_dropped_blocked"] > 0
    # the CC's telemetry log is a real .tlog that pymavlink reads
    log = mavutil.mavlink_connection(str(tmp_path / "run" / "cc.tlog"))
    kinds = {}
    while (msg := log.recv_match()) is not None:
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
    assert kinds["SET_POSITION_TARGET_LOCAL_NED"] >= SLOTS * sc.n_uav
    assert kinds["HEARTBEAT"] >= sc.n_uav
    assert kinds["NAMED_VALUE_FLOAT"] >= 3 * sil["successes"]
    assert kinds["COMMAND_ACK"] >= 2 * sc.n_uav
    resolved = (tmp_path / "run" / "config.yaml").read_text()
    assert f"name: {name}" in resolved
    if name == "paper":
        check_tlog_with_pymavlink_tools(tmp_path / "run" / "cc.tlog")
    else:
        assert "vehicles_per_process: 4" in resolved


def _tool(name: str, *args: str) -> str:
    exe = Path(sys.executable).parent / name
    p = subprocess.run([sys.executable, str(exe), *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout


def check_tlog_with_pymavlink_tools(tlog: Path) -> None:
    """pymavlink's own tools read the CC's log: no loss on the autopilots' and the CC's links
    (mavloss.py; the payload's parts that the radio dropped are its only gaps), and
    mavflightmodes.py finds the mission's modes with the time spent in GUIDED that the log's
    own timestamps give (the tool extrapolates the last mode's time from the file's byte rate,
    so only the modes between two changes are exact)."""
    for filt in (["--compid", "1"], ["--sysid", "255"]):
        out = _tool("mavloss.py", *filt, str(tlog))
        total = [ln for ln in out.splitlines() if ln.startswith("Total")][-1]
        assert re.search(r"packets, 0 lost 0\.0%", total), total
    log = mavutil.mavlink_connection(str(tlog))
    changes: list[tuple[str, float]] = []           # (mode, time) as the tool follows them
    while (msg := log.recv_match(type=["SYS_STATUS", "HEARTBEAT"],
                                 condition=f'MAV.flightmode!="{log.flightmode}"')) is not None:
        changes.append((log.flightmode, msg._timestamp))
    out = _tool("mavflightmodes.py", str(tlog))
    rows = {r[0]: int(r[1]) * 3600 + int(r[2]) * 60 + int(r[3])
            for r in re.findall(r"^(\w+)\s+(\d+):(\d\d):(\d\d) ([\d.]+)%$", out, re.M)}
    assert set(rows) >= {"GUIDED", "LOITER"}, out
    guided = sum(t1 - t0 for (m0, t0), (_, t1) in zip(changes, changes[1:]) if m0 == "GUIDED")
    assert guided > 0 and abs(rows["GUIDED"] - guided) <= 1.0, (rows, guided)

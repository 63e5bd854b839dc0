"""`scc check`: bad scenarios refused in one line, expectations judged, JUnit written, and the
scenario library run as CI runs it."""
from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from scc.config import load_scenario
from scc.expectations import Bound, equal_traces, evaluate, reengaged_within
from scc.events import Event
from scc.testing import check_scenario
from tests.conftest import CONFIGS, ROOT

SCENARIOS = ROOT / "scenarios"


def scc(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scc.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


def write(tmp_path: Path, name: str, body: dict) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"base": str(SCENARIOS / "base" / "paper.yaml"), "name": name, **body}))
    return path


# --- judging, without processes ------------------------------------------------------------------
def test_bounds_hold_inclusively_and_name_what_failed():
    b = Bound(min=1, max=2)
    assert b.holds(1) and b.holds(2) and not b.holds(2.0001) and not b.holds(0.99)
    sc = load_scenario(CONFIGS / "paper.yaml", ["expect={service_failure_rate: {max: 0.01}, "
                                                "sil: {fleet: {failsafes: {min: 1}}}}"])
    verdicts = evaluate(sc.expect, sc, {"slots": 60, "service_failure_rate": 0.02,
                                        "sil": {"fleet": {"failsafes": 1}}}, None)
    assert [(v.name, v.passed) for v in verdicts] == [("service_failure_rate", False),
                                                       ("sil.fleet.failsafes", True)]
    assert verdicts[0].line() == "FAIL  service_failure_rate = 0.02  (expected <= 0.01)"
    missing = evaluate(sc.expect, sc, {"slots": 60, "service_failure_rate": 0.0}, None)[1]
    assert not missing.passed and missing.measured == "not measured"


def test_per_ue_bounds_read_the_trace():
    sc = load_scenario(CONFIGS / "paper.yaml", ["expect={ue: {2: {max_expected_mse: {max: 50}, "
                                                "service_failure_rate: {max: 0.25}}}}"])
    mse = np.full((4, 15), 10.0)
    mse[1, 1] = 120.0                                   # UE 2 over MSE_req (100) in 1 of 4 slots
    traces = {"exp_mse": mse, "ils_err": np.zeros((4, 15))}
    v = evaluate(sc.expect, sc, {"slots": 4}, traces)
    assert [(x.name, x.passed, x.measured) for x in v] == [
        ("ue 2 max_expected_mse", False, "120"), ("ue 2 service_failure_rate", True, "0.25")]


def test_reengaged_within_counts_from_the_events_end():
    ev = Event.model_validate({"at_s": 20, "duration_s": 6, "command_outage": {"uav": 3}})
    assert reengaged_within([[23.0, 29.0]], [ev], 60, 3.0) == (True, "3 s after the event's end")
    assert not reengaged_within([[23.0, 29.5]], [ev], 60, 3.0)[0]          # 3.5 s after 26 s
    assert not reengaged_within([[23.0, None]], [ev], 60, 3.0)[0]          # never re-engaged
    assert reengaged_within([[40.0, 55.0]], [ev], 60, 3.0)[0]              # another story


def test_equal_traces_names_the_first_difference():
    a = {"phi": np.zeros((5, 2), bool), "u": np.zeros((5, 2))}
    b = {"phi": a["phi"].copy(), "u": a["u"].copy()}
    assert equal_traces(a, b).passed
    b["u"][3, 1] = 1e-12
    v = equal_traces(a, b)
    assert not v.passed and v.measured == "u differs from slot 3"


# --- bad input: exit 2, one line ------------------------------------------------------------------
@pytest.mark.parametrize("body, message", [
    ({"events": [{"at_s": 5, "command_outge": {"uav": 1}}], "expect": {"slots": {"min": 1}}},
     "events[0].command_outge: unknown field"),
    ({"events": [{"at_s": 500, "command_outage": {"uav": 1}}], "expect": {"slots": {"min": 1}}},
     "events[0].at_s: 500 s is outside the run (60 s)"),
    ({"events": [{"at_s": 5, "command_outage": {"uav": 12}}], "expect": {"slots": {"min": 1}}},
     "events[0].command_outage.uav: UAV_A 12 does not exist (N_A = 8)"),
    ({"events": [{"at_s": 5, "duration_s": 2, "command_outage": {"uav": 1}}],
      "expect": {"sil_equals_batch": True}}, "expect.sil_equals_batch: events[0] command_outage"),
    ({"expect": {"servce_failure_rate": {"max": 1}}}, "servce_failure_rate: not a key of metrics.json"),
    ({}, "expect: a scenario to check needs expectations"),
])
def test_bad_scenarios_exit_2_with_one_line_naming_file_and_field(tmp_path, body, message):
    path = write(tmp_path, "bad", body)
    r = scc("check", str(path), "--out", str(tmp_path / "runs"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and message in lines[0], r.stderr
    assert not (tmp_path / "runs").exists()                        # nothing ran


def test_scc_sim_refuses_events_it_does_not_model(tmp_path):
    path = write(tmp_path, "outage", {"events": [{"at_s": 5, "duration_s": 2, "command_outage": {"uav": 1}}]})
    r = scc("sim", str(path))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "events[0] command_outage: the batch engine models sensing-link events only" in r.stderr


# --- runs ----------------------------------------------------------------------------------------
def test_a_violated_expectation_fails_with_exit_1_and_names_it_in_junit(tmp_path):
    """A bound on E[MSE] below anything a run reaches, beside one that holds."""
    bad = write(tmp_path, "fails", {"slots": 8, "expect": {"max_expected_mse": {"max": 0.001},
                                                           "slots": {"min": 8}}})
    junit = tmp_path / "junit.xml"
    r = scc("check", str(bad), "--out", str(tmp_path / "runs"), "--junit", str(junit))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "FAIL  max_expected_mse = " in r.stdout and "(expected <= 0.001)" in r.stdout
    assert "PASS  slots = 8" in r.stdout and "FAIL fails" in r.stdout and "0 of 1 scenarios passed" in r.stdout
    suite = ET.parse(junit).getroot()
    assert suite.get("tests") == "1" and suite.get("failures") == "1"
    case = next(suite.iter("testcase"))
    assert case.get("name") == "fails" and "max_expected_mse" in case.find("failure").get("message")
    assert "PASS  slots = 8" in case.find("system-out").text
    assert (tmp_path / "runs" / "fails" / "metrics.json").exists()


def test_set_changes_a_bound_like_any_field_and_the_helper_reports_it(tmp_path):
    path = write(tmp_path, "tight", {"slots": 8, "expect": {"slots": {"min": 8}}})
    result = check_scenario(path, tmp_path / "runs", ["expect.slots.min=9"])
    assert not result.passed and "FAIL  slots = 8  (expected >= 9)" in result.report()
    assert result.metrics["slots"] == 8 and (result.run_dir / "traces.npz").exists()


def test_the_scenario_library_holds(tmp_path):
    """What CI runs: every scenario of scenarios/ through scc check (lockstep; latency in real
    time, mostly waiting: three side by side), each expectation holding."""
    files = sorted(str(p) for p in SCENARIOS.glob("*.yaml"))
    assert len(files) >= 8
    junit = tmp_path / "library.xml"
    r = scc("check", *files, "--out", str(tmp_path / "runs"), "--junit", str(junit), "--jobs", "3")
    assert r.returncode == 0, r.stdout + r.stderr
    suite = ET.parse(junit).getroot()
    assert suite.get("tests") == str(len(files)) and suite.get("failures") == "0"
    runs = tmp_path / "runs"
    blackout_blocks_its_window_only(runs / "radio_blackout")
    outage_fails_safe_in_time_and_is_reengaged(runs / "command_outage")


def blackout_blocks_its_window_only(run: Path) -> None:
    """2 s at 30 s: slots 30 and 31 (reports at 30 and 31 s, their requests after the ticks at
    30 and 31 s) lose every scheduled report part, on every UAV_A, and no other slot loses one
    to it (the parts of a request the blackout drops are counted as such)."""
    tr = np.load(run / "traces.npz")
    link = json.loads((run / "metrics.json").read_text())["sil"]["link"]
    phi, success = tr["phi"], tr["success"]
    assert tr["blocked"][30:32].all() and not tr["blocked"][:30].any() and not tr["blocked"][32:].any()
    assert not success[30:32].any() and phi[30:32].any()           # something was scheduled then
    lost = link.get("sense_dropped_blocked", 0) + link.get("sense_dropped_no_request", 0)
    assert lost == 3 * int(phi[30:32].sum())


def outage_fails_safe_in_time_and_is_reengaged(run: Path) -> None:
    """A 6 s outage from 20 s of UAV_A 3 with the 3 s setpoint timeout: cc.tlog shows its
    autopilot leave GUIDED for BRAKE with a CRITICAL status and come back to GUIDED, once; the
    CC counted the time out of control from within one slot of 20 + 3 s to within 4 s of the
    outage's end (26 s)."""
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(run / "cc.tlog"))
    modes = []
    while (msg := log.recv_match(type="HEARTBEAT")) is not None:
        if msg.get_srcSystem() == 3 and msg.get_srcComponent() == 1 and msg.type != 6:
            state = (msg.custom_mode, msg.system_status)
            if not modes or modes[-1] != state:
                modes.append(state)
    guided, brake, critical = 4, 17, 5                       # ArduCopter's modes, MAV_STATE_CRITICAL
    mission = [m for m, _ in modes[modes.index((guided, 4)):]]
    assert mission[:3] == [guided, brake, guided] and (brake, critical) in modes
    fleet = json.loads((run / "metrics.json").read_text())["sil"]["fleet"]["per_vehicle"]["3"]
    (start, stop), = fleet["out_of_control"]
    assert 23.0 <= start <= 24.0 + 1e-9 and 26.0 < stop <= 30.0


def test_the_status_line_shows_on_a_terminal_only():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True
    from scc.check import StatusLine
    quiet, tty = io.StringIO(), Tty()
    for stream in (quiet, tty):
        line = StatusLine(stream, 3)
        line.show(["burst_loss", "silent_beacon"], 1)
        line.clear()
    assert quiet.getvalue() == ""
    assert "1 of 3 done" in tty.getvalue() and "running burst_loss, silent_beacon" in tty.getvalue()

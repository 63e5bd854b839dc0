"""A scenario's vehicle events in real SIL runs (lockstep, real processes): a vehicle_crash kills
its vehicle process (restarted and rejoined with sil.restart: on-failure, the end of the run
without), an autopilot_reboot leaves a HEARTBEAT gap of its window in the CC's telemetry log
before the vehicle is flown again, and a second ground station's gcs_mode is a takeover the CC
re-engages, in the mission and in the flight phase. The runs fly at 10 m (a re-flown vehicle
is back in a few seconds of sim time) and give vehicle_lost_s room for that. Every process
signalled or read here is one the test started."""
from __future__ import annotations

import json

import pytest
from pymavlink import mavutil

from scc.config import load_scenario, scenario_to_dict
from scc.sil.launch import SilError, free_port, run_sil
from tests.conftest import CONFIGS, GROUPED, grouped_config

LOW_M = 10.0
"""The runs' altitude: a take-off takes 4 s of sim time instead of 20."""


def events_config(tmp_path, events: list[dict], per_process: int = GROUPED, **sil):
    """The paper's scenario at LOW_M with ``events``, vehicle_lost_s long enough for a vehicle
    to be flown again, and every UAV_A sensed in every slot: the CC then waits for every
    vehicle process each slot, so none answers its HEARTBEAT requests slots behind the CC
    and the CC's telemetry log tells when a vehicle went silent or changed mode to a slot."""
    paper = scenario_to_dict(load_scenario(CONFIGS / "paper.yaml"))
    return grouped_config(tmp_path, per_process=per_process, events=events,
                          geometry={**paper["geometry"], "altitude_m": LOW_M},
                          scheme={**paper["scheme"], "name": "continuous"},
                          sil={"vehicle_lost_s": 60.0, **sil})


def run(tmp_path, cfg, sc, slots: int, **options) -> dict:
    return run_sil(str(cfg), sc, slots=slots, out=str(tmp_path / "run"),
                   router=f"tcp/127.0.0.1:{free_port()}", **options)


def heartbeats(tlog, sysid: int, mission: bool = True) -> list[tuple[float | None, str]]:
    """Vehicle ``sysid``'s autopilot HEARTBEATs in the CC's telemetry log during the mission
    (all of them: ``mission=False``), each with the mission time the CC had reached when it
    came in: that of the last acceleration target it had sent (stamped with its sub-slot's
    time; None before the mission)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    seen, sim = [], None
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            sim = msg.time_boot_ms / 1000.0
        elif (kind == "HEARTBEAT" and (sim is not None or not mission)
              and msg.get_srcSystem() == sysid and msg.get_srcComponent() == 1):
            seen.append((sim, mavutil.mode_string_v10(msg)))
    return seen


def heartbeat_requests(tlog) -> int:
    """MAV_CMD_REQUEST_MESSAGE(HEARTBEAT) the CC sent during the mission (between its first and
    its last acceleration target; the hold at the end asks each vehicle once)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    kinds = []
    while (msg := log.recv_match()) is not None:
        kinds.append("target" if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" else
                     "request" if (msg.get_type() == "COMMAND_LONG"
                                   and msg.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE
                                   and msg.param1 == mavutil.mavlink.MAVLINK_MSG_ID_HEARTBEAT) else "")
    targets = [i for i, k in enumerate(kinds) if k == "target"]
    return kinds[targets[0]:targets[-1]].count("request")


def others_untouched(per: dict, j: int) -> bool:
    return all(v["takeovers"] == v["failsafes"] == v["reengagements"] == 0 and not v["out_of_control"]
               for k, v in per.items() if k != str(j))


def test_gcs_mode_in_the_mission_is_a_takeover_the_cc_re_engages(tmp_path):
    cfg, sc = events_config(tmp_path, [{"at_s": 4.0, "gcs_mode": {"uav": 2, "mode": "LOITER"}}])
    m = run(tmp_path, cfg, sc, slots=12)
    per = m["sil"]["fleet"]["per_vehicle"]
    v2 = per["2"]
    assert v2["takeovers"] == 1 and v2["failsafes"] == 0 and v2["reengagements"] == 1, v2
    assert v2["phase"] == "ready" and v2["losses"] == 0
    # out of control from the first HEARTBEAT in LOITER (one each slot and one at once on the
    # mode change; one may come in a slot late) to the first in GUIDED again, each
    # noticed by the watch at the next slot's start: on the mission clock, the events' time base
    [[start, end]] = v2["out_of_control"]
    beats = heartbeats(tmp_path / "run" / "cc.tlog", 2)
    loiter = next(t for t, mode in beats if mode == "LOITER")
    guided = next(t for t, mode in beats if mode == "GUIDED" and t > loiter)
    assert all(mode == "GUIDED" for t, mode in beats if t < 4.0)
    assert 4.0 <= start and loiter <= start <= loiter + 1.1, (start, beats)
    assert guided <= end <= guided + 1.1, (end, beats)
    assert v2["out_of_control_s"] == pytest.approx(end - start, abs=1e-3)
    assert others_untouched(per, 2)
    # the watch saw it all in the vehicles' own HEARTBEATs on sim time, one per slot:
    # the CC asks none of them (it asks only external autopilots)
    assert heartbeat_requests(tmp_path / "run" / "cc.tlog") == 0
    assert len([t for t, _ in beats if t is not None]) >= 12
    assert m["sil"]["vehicles"]["2"].get("wrong_sysid", 0) == 0    # system 255 is let in


def test_an_autopilot_reboot_is_a_heartbeat_gap_of_its_window_then_the_cc_flies_it_again(tmp_path):
    at, window = 4.0, 5.0
    cfg, sc = events_config(tmp_path, [{"at_s": at, "duration_s": window,
                                        "autopilot_reboot": {"uav": 5}}])
    m = run(tmp_path, cfg, sc, slots=35)
    beats = heartbeats(tmp_path / "run" / "cc.tlog", 5)
    # a HEARTBEAT each slot (the vehicle's on sim time, in its answer to the slot's steps; one
    # that comes in a slot late leaves a gap of 2 s); the reboot's is its window: from the last
    # before it to the first of the booted autopilot, in its boot mode (ArduCopter's STABILIZE)
    first = next(i for i, (t, mode) in enumerate(beats) if t > at and mode == "STABILIZE")
    gap = beats[first][0] - beats[first - 1][0]
    assert window - 1.0 <= gap <= window + 2.0, beats
    assert beats[first - 1][1] == "GUIDED" and beats[first][0] >= at + window, beats
    assert max(b[0] - a[0] for a, b in zip(beats, beats[1:])) == gap
    v5 = m["sil"]["fleet"]["per_vehicle"]["5"]
    assert v5["takeovers"] + v5["failsafes"] == 1 and v5["reengagements"] == 1, v5
    assert v5["phase"] == "ready" and v5["losses"] == 0
    [[start, end]] = v5["out_of_control"]
    assert at + window <= start <= beats[first][0] + 1.1, (start, beats)
    assert end > start + LOW_M / 2.5                          # it took off again
    assert others_untouched(m["sil"]["fleet"]["per_vehicle"], 5)


def test_vehicle_events_in_the_flight_phase_do_not_keep_it_from_completing(tmp_path):
    # at 2 s of the flight phase UAV_A 3 and 6 are climbing under their take-offs (GUIDED):
    # another ground station switches 3 to LOITER, which ends its take-off (the CC asks for
    # GUIDED again and flies it up); 6's autopilot reboots for 3 s (it comes down, boots
    # disarmed; the CC's rounds of flight-phase ticks go on without its answers and fly it again)
    cfg, sc = events_config(tmp_path, [
        {"at_s": 2.0, "during": "takeoff", "gcs_mode": {"uav": 3, "mode": "LOITER"}},
        {"at_s": 2.0, "during": "takeoff", "autopilot_reboot": {"uav": 6}}])
    m = run(tmp_path, cfg, sc, slots=3)
    per = m["sil"]["fleet"]["per_vehicle"]
    assert all(v["phase"] == "ready" and v["losses"] == 0 for v in per.values()), per
    tlog = tmp_path / "run" / "cc.tlog"
    modes3 = [mode for t, mode in heartbeats(tlog, 3, mission=False) if t is None]
    modes6 = [mode for t, mode in heartbeats(tlog, 6, mission=False) if t is None]
    assert "LOITER" in modes3 and modes3[-1] == "GUIDED", modes3
    assert modes6.index("GUIDED") < modes6.index("STABILIZE", modes6.index("GUIDED")), modes6


def test_a_vehicle_crash_restarts_its_process_once_and_its_vehicles_rejoin(tmp_path):
    cfg, sc = events_config(tmp_path, [{"at_s": 3.0, "vehicle_crash": {"uav": 2}}],
                            restart="on-failure")
    m = run(tmp_path, cfg, sc, slots=25)
    # the process of UAV_A 1-4 died at 3 s and was started again, once: the restarted one
    # (--restarted) did not crash again on the slot the CC played again for it
    assert m["sil"]["restarts"] == [{"process": "uav-1-4", "returncode": 1, "restart": 1}]
    log = (tmp_path / "run" / "logs" / "uav-1-4.log").read_text()
    assert log.count("events[0] vehicle_crash") == 1 and "restart 1 of 3" in log
    per = m["sil"]["fleet"]["per_vehicle"]
    for j in "1234":                              # on the ground, disarmed: flown again
        v = per[j]
        assert v["takeovers"] + v["failsafes"] == 1 and v["reengagements"] == 1, (j, v)
        assert v["phase"] == "ready" and v["out_of_control"][0][0] >= 3.0, (j, v)
    assert all(v["takeovers"] + v["failsafes"] == 0 for j, v in per.items() if j not in "1234")
    lines = (tmp_path / "run" / "slots.jsonl").read_text().splitlines()
    assert [json.loads(x)["slot"] for x in lines] == list(range(25))


def test_a_vehicle_crash_without_restarts_ends_the_run_naming_the_process(tmp_path):
    cfg, sc = events_config(tmp_path, [{"at_s": 1.0, "vehicle_crash": {"uav": 6}}])
    with pytest.raises(SilError) as err:
        run(tmp_path, cfg, sc, slots=10)
    assert err.value.exit_code == 1
    assert "'uav-5-8' exited with code 1" in str(err.value)
    assert "events[0] vehicle_crash" in str(err.value)

"""A scenario's vehicle events without processes: when they fire (uav_sim.events.Timeline, tick
by tick), what a reboot and another ground station's mode command do to a SimVehicle, the
crash itself, the CC's out-of-control intervals on the mission clock (cc.fleet) and the
launcher's refusal of a mode the vehicles do not fly. The SIL runs are
tests/test_sil_vehicle_events.py."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from cc.fleet import Fleet, Phase
from cc.flight_plan import FlightPlan
from scc.bus.protocol import Tick
from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.events import REBOOT_DEFAULT_S, Event
from scc.flavours.ardupilot import ARDUPILOT
from scc.flavours.px4 import PX4
from scc.mavlink import commands, ids, setpoints
from scc.mavlink.geodesy import Origin
from scc.mavlink.node import Node
from scc.mavlink.signing import key_of
from scc.sil.launch import vehicle_event_refusal
from tests.conftest import ROOT
from tests.test_config_validation import PAPER, run_cli
from tests.test_mavlink import parse, sent
from uav_sim.events import OtherGcs, Timeline, VehicleEvents, phase_time
from uav_sim.vehicle import SimVehicle

SLOT_S, SUBS, UAV, BOOT = 1.0, 10, 4, 500.0


def event(**kw) -> Event:
    return Event.model_validate(kw)


def mission_ticks(first: int, last: int, subs: int = SUBS) -> list[Tick]:
    return [Tick(t, s) for t in range(first, last + 1) for s in range(subs)]


def flight_ticks(n: int) -> list[Tick]:
    return [Tick(-1, k) for k in range(n)]


def play(timeline: Timeline, ticks) -> list[tuple[Tick, str]]:
    """(tick, what fired) over ``ticks``."""
    return [(tick, d.where + (" boot" if d.boot else "")) for tick in ticks for d in timeline.due(tick)]


# --- when: the crossing rule ---------------------------------------------------------------------
def test_an_event_fires_once_at_the_first_tick_at_or_after_it():
    """Catches: firing at the tick before at_s, or at the one after a tick exactly at at_s
    (off by one tick), firing again when the CC plays a slot again, another vehicle's event."""
    evs = [event(at_s=2.35, gcs_mode={"uav": UAV, "mode": "LOITER"}),
           event(at_s=3.0, gcs_mode={"uav": UAV, "mode": "BRAKE"}),
           event(at_s=1.0, vehicle_crash={"uav": UAV + 1})]
    tl = Timeline(evs, UAV, SLOT_S, SUBS)
    fired = play(tl, flight_ticks(30) + mission_ticks(0, 3))
    assert fired == [(Tick(2, 4), "events[0] gcs_mode"), (Tick(3, 0), "events[1] gcs_mode")]
    assert play(tl, mission_ticks(2, 4)) == []            # slots 2-3 played again, then 4
    assert tl.pending == []


def test_tick_times_a_rounding_below_at_s_still_fire_on_that_tick():
    """(t + s/subs) * dt is not exact in binary: 3 * 0.1 is 0.30000000000000004, but
    (0 + 7/10) * 0.7 is 0.48999999999999994 < 0.49; the event at 0.49 fires at that tick."""
    tick = Tick(0, 7)
    assert phase_time(tick, 0.7, 10)[1] < 0.49
    tl = Timeline([event(at_s=0.49, gcs_mode={"uav": UAV, "mode": "LOITER"})], UAV, 0.7, 10)
    assert [t for t, _ in play(tl, mission_ticks(0, 1))] == [tick]


def test_each_phase_counts_its_own_time():
    """Catches a wrong phase base: the flight phase's ticks (slot -1, sub n) are at n dt/subs
    from its first tick, not at tick_time_s's (-1 + n/subs) dt, and a mission event never
    fires in the flight phase (nor a flight-phase event in the mission)."""
    evs = [event(at_s=0.5, during="takeoff", gcs_mode={"uav": UAV, "mode": "LOITER"}),
           event(at_s=0.5, gcs_mode={"uav": UAV, "mode": "BRAKE"}),
           event(at_s=0.0, vehicle_crash={"uav": UAV}),
           event(at_s=40.0, during="takeoff", gcs_mode={"uav": UAV, "mode": "LOITER"})]
    tl = Timeline(evs, UAV, SLOT_S, SUBS)
    fired = play(tl, flight_ticks(30) + mission_ticks(0, 60))
    assert fired == [(Tick(-1, 5), "events[0] gcs_mode"), (Tick(0, 0), "events[2] vehicle_crash"),
                     (Tick(0, 5), "events[1] gcs_mode")]     # events[3]: the phase ended first


def test_a_restarted_process_fires_nothing_at_or_before_its_first_tick():
    """Catches firing on restart: the process that crashed at 5.0 is started again, and its
    first tick is slot 5's, played again for it; a crash at 5.0 firing again would crash it
    until sil.max_restarts. A fresh process (the run's first) fires an event at its first tick."""
    evs = [event(at_s=5.0, vehicle_crash={"uav": UAV}), event(at_s=4.0, gcs_mode={"uav": UAV, "mode": "LOITER"}),
           event(at_s=7.0, gcs_mode={"uav": UAV, "mode": "BRAKE"})]
    tl = Timeline(evs, UAV, SLOT_S, SUBS, restarted=True)
    assert play(tl, mission_ticks(5, 8)) == [(Tick(7, 0), "events[2] gcs_mode")]
    fresh = Timeline(evs[:1], UAV, SLOT_S, SUBS)
    assert play(fresh, [Tick(5, 0)]) == [(Tick(5, 0), "events[0] vehicle_crash")]
    in_flight = Timeline(evs, UAV, SLOT_S, SUBS, restarted=True)   # restarted in the flight phase
    assert [t for t, _ in play(in_flight, flight_ticks(40)[12:] + mission_ticks(0, 7))] == \
        [Tick(4, 0), Tick(5, 0), Tick(7, 0)]


def test_a_reboot_boots_at_the_first_tick_after_its_window_and_the_final_tick_fires_nothing():
    """Real time: ticks come once a slot, so a window shorter than a slot ends at the next one;
    catches a boot that waits for a tick to cross its end exactly (it would never come) and a
    flight-phase reboot the mission starts in (it boots at slot 0)."""
    tl = Timeline([event(at_s=2.0, duration_s=0.25, autopilot_reboot={"uav": UAV})], UAV, SLOT_S, SUBS)
    assert tl.due(Tick(1)) == []
    [down] = tl.due(Tick(2))
    assert down.where == "events[0] autopilot_reboot" and not down.boot
    tl.boot_at(down, run_end_s=60.0)
    assert [(d.at_s, d.boot) for d in tl.due(Tick(3))] == [(2.25, True)]
    lockstep = event(at_s=1.0, during="takeoff", autopilot_reboot={"uav": UAV})
    tl = Timeline([lockstep], UAV, SLOT_S, SUBS)
    [down] = tl.due(Tick(-1, 10))
    tl.boot_at(down, run_end_s=60.0)
    assert tl.due(Tick(-1, 11)) == [] and tl.due(Tick(0, 0, final=True)) == []
    [boot] = tl.due(Tick(0, 0))
    assert boot.boot and boot.at_s == 1.0 + REBOOT_DEFAULT_S


# --- what: the vehicle --------------------------------------------------------------------------------
def hovering(world, flavour: str, key: bytes | None = None) -> tuple[SimVehicle, Node]:
    """Flown as the CC flies it (mode, arm, take-off to 50 m on flight-phase ticks), at its
    first slot tick, armed in the mission mode (GUIDED / OFFBOARD)."""
    cc = Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)
    v = SimVehicle(world, UAV, 2, flavour=flavour, boot_wall_s=BOOT)
    if key is not None:
        v.sign_with(key)
        cc.sign(key, UAV)
    fl = v.autopilot.flavour

    def mode(name: str) -> None:
        c = fl.command(name)
        v.handle(sent(cc, commands.send_mode_command, UAV, c.base_mode, c.main, c.sub), BOOT)
    if not fl.arms_before_mission_mode:
        mode(fl.mission_mode)
    v.handle(sent(cc, commands.send_arm, UAV, True), BOOT)
    v.tick(-1, -1.0)
    alt = fl.takeoff_param7(50.0, v.autopilot.telemetry.ident.origin.alt_m)
    v.handle(sent(cc, commands.send_command_long, UAV, ids.AUTOPILOT_COMPONENT_ID,
                  M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt), BOOT)
    for n in range(1, 400):
        v.tick(-1, -1.0 + n * 0.1)
    v.tick(0, 0.0)
    v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, 0.0, 0.0), BOOT)
    mode(fl.mission_mode)
    assert v.autopilot.in_mission_mode and v.altitude_m == pytest.approx(50.0, abs=0.1)
    return v, cc


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_an_autopilot_reboot_silences_it_the_airframe_falls_and_it_boots_afresh(paper_world, flavour):
    """Catches: an autopilot that answers or sends its HEARTBEAT while down, a truth that goes
    NaN or underground, a boot that keeps the armed state, mode or boot time, parameters lost."""
    v, cc = hovering(paper_world, flavour)
    fl = v.autopilot.flavour
    v.autopilot.core.params.set_key("failsafe_timeout_s", 7.0)     # as a PARAM_SET would
    ev = VehicleEvents(Timeline([event(at_s=2.0, autopilot_reboot={"uav": UAV})], UAV, SLOT_S, SUBS),
                       v, OtherGcs(None, UAV), 60.0)
    ask = sent(cc, commands.send_request_message, UAV, M.MAVLINK_MSG_ID_HEARTBEAT)
    wall, heights, heard = BOOT + 100.0, [], []
    for tick in mission_ticks(0, 9):
        wall += 0.1
        ev.before(tick, wall)
        out = v.tick(tick.slot, phase_time(tick, SLOT_S, SUBS)[1]) + ev.after(wall)
        out += v.handle(ask, wall) + v.poll(wall)
        heard.append((tick, [m.get_type() for m in parse(b"".join(out))]))
        heights.append(v.altitude_m)
        assert np.all(np.isfinite(v.x)) and v.altitude_m >= 0.0
    # down from after tick 2.0 (whose frames went out) to 5.0 (REBOOT_DEFAULT_S)
    silent = {tick for tick, types in heard if "HEARTBEAT" not in types}
    assert set(mission_ticks(2, 4)[1:]) <= silent <= set(mission_ticks(2, 4))
    # the truth moves at slot ticks: it fell at 10 m/s from 2.0 s and lies on the ground
    assert heights[29] == pytest.approx(50.0, abs=0.1) and heights[30] == pytest.approx(40.0, abs=0.1)
    assert heights[-1] == 0.0
    ap = v.autopilot
    assert not ap.armed and ap.mode == fl.boot_mode and not v.autopilot_down
    assert ap.telemetry.ident.boot_wall_s == pytest.approx(BOOT + 105.1)   # booted at tick 5.0
    assert ap.params["failsafe_timeout_s"] == 7.0             # its parameter storage survives


def test_counters_and_signing_survive_a_reboot(paper_world):
    key = key_of("passphrase-4")
    v, cc = hovering(paper_world, "ardupilot", key)
    v.handle(sent(Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID), commands.send_arm, UAV, False),
             BOOT + 1)                                   # unsigned: refused and counted
    before = dict(v.counters)
    assert before["unsigned"] == 1
    v.shut_down()
    assert v.handle(sent(cc, commands.send_arm, UAV, False), BOOT + 2) == []
    v.boot(BOOT + 3)
    assert {k: n for k, n in v.counters.items() if n} == {k: n for k, n in before.items() if n}
    replies = parse_signed(v.handle(sent(cc, commands.send_request_message, UAV, 0), BOOT + 4), key)
    assert [m.get_type() for m in replies] == ["COMMAND_ACK", "HEARTBEAT"]


def parse_signed(frames: list[bytes], key: bytes) -> list:
    """Messages of ``frames`` that pass the CC's signature check under ``key``."""
    rx = Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)
    rx.sign(key)
    return rx.parse(b"".join(frames))


@pytest.mark.parametrize(("flavour", "mode", "expected"),
                         [("ardupilot", "LOITER", "LOITER"), ("px4", "AUTO.LOITER", "LOITER"),
                          ("px4", "POSCTL", "POSCTL")])
def test_gcs_mode_is_a_signed_do_set_mode_from_system_255_that_the_vehicle_takes(
        paper_world, flavour, mode, expected):
    """Catches a frame the vehicle refuses (unsigned, a system id it does not take, the wrong
    encoding) and an event that does nothing."""
    key = key_of("passphrase-4")
    v, _ = hovering(paper_world, flavour, key)
    gcs = OtherGcs(key, link_id=UAV)
    frame = gcs.set_mode(v, mode)
    [msg] = parse_signed([frame], key)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (255, ids.OTHER_GCS_COMPONENT_ID)
    assert msg.get_type() == "COMMAND_LONG" and msg.command == M.MAV_CMD_DO_SET_MODE
    [ack] = parse_signed(v.handle(frame, BOOT + 1), key)
    assert ack.get_type() == "COMMAND_ACK" and ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_component == ids.OTHER_GCS_COMPONENT_ID
    assert v.autopilot.mode == expected and v.autopilot.armed
    other, _ = hovering(paper_world, flavour, key_of("another-passphrase"))
    assert other.handle(OtherGcs(key, UAV).set_mode(other, mode), BOOT + 1) == []
    assert other.counters["bad_signature"] == 1 and other.autopilot.mode != expected


def test_a_vehicle_crash_dies_before_its_tick_and_a_real_one_exits_1_naming_it(paper_world):
    v = SimVehicle(paper_world, UAV, 2, boot_wall_s=BOOT)
    died = []

    def die(where):
        died.append(where)
        raise SystemExit(1)
    ev = VehicleEvents(Timeline([event(at_s=1.0, vehicle_crash={"uav": UAV})], UAV, SLOT_S, SUBS),
                       v, OtherGcs(None, UAV), 60.0, die=die)
    ev.before(Tick(0, 9), BOOT)
    with pytest.raises(SystemExit):
        ev.before(Tick(1, 0), BOOT)
    assert died == ["events[0] vehicle_crash"] and v.slot == -1
    p = subprocess.run([sys.executable, "-c", "from uav_sim.events import crash; "
                        "crash('events[3] vehicle_crash'); print('survived')"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and p.stdout == ""
    assert p.stderr.strip().splitlines() == ["uav_sim: events[3] vehicle_crash: the vehicle process crashes"]


# --- the CC: out of control on the mission clock --------------------------------------------------------
def ready_fleet(flavour=ARDUPILOT) -> Fleet:
    fleet = Fleet(2, FlightPlan(Origin(0.0, 0.0, 0.0), [(0, 0), (10, 0)], 50.0, 1.0), lost_s=30.0)
    for view in fleet.views.values():
        view.sysid, view.flavour, view.mode, view.armed = view.uav, flavour, flavour.mission_mode, True
        view.phase, view.last_heartbeat = Phase.READY, 0.0
    return fleet


def taken_over(fleet: Fleet, j: int, now: float, back: bool = False) -> None:
    view = fleet.views[j]
    view.mode = view.flavour.mission_mode if back else view.flavour.hold_mode
    fleet.step(view, now, wall=now)


def test_out_of_control_intervals_are_on_the_mission_clock():
    """Catches intervals on the CC's clock (lockstep: the flight phase's sim time included,
    here 40 s): they must be in the time base of the mission events' at_s. A takeover in the
    flight phase comes out before slot 0 (negative)."""
    fleet = ready_fleet()
    taken_over(fleet, 1, 10.0)
    taken_over(fleet, 1, 12.5, back=True)
    fleet.start_mission(zero=40.0)                       # slot 0 at 40 s of the CC's clock
    taken_over(fleet, 2, 45.0)
    taken_over(fleet, 2, 47.0, back=True)
    taken_over(fleet, 2, 50.0)
    fleet.close_mission(40.0 + 20.0)                     # the run's end: 20 slots of 1 s
    per = fleet.summary()["per_vehicle"]
    assert per["1"]["out_of_control"] == [[-30.0, -27.5]]
    assert per["2"]["out_of_control"] == [[5.0, 7.0], [10.0, 20.0]]
    assert per["2"]["out_of_control_s"] == 12.0 and per["2"]["takeovers"] == 2


def test_out_of_control_intervals_survive_a_cc_resume():
    """Catches intervals lost in the checkpoint, or shifted again onto the resumed CC's clock
    (real time: it restarts at 0, and where its slots start is known only at start_mission)."""
    fleet = ready_fleet()
    fleet.start_mission(zero=3.0)
    taken_over(fleet, 1, 5.0)
    taken_over(fleet, 1, 6.0, back=True)
    taken_over(fleet, 2, 8.0)                             # still out when the CC dies
    records = {j: v.mission_record(9.0) for j, v in fleet.views.items()}
    resumed = ready_fleet()
    for j in resumed.views:
        resumed.rejoin(j, records[j], now=0.5)            # on the new process's clock
    assert resumed.views[2].phase is Phase.REENGAGING
    taken_over(resumed, 2, 1.5, back=True)                # back while the resumed CC settles
    resumed.start_mission(zero=-4.0)                      # its slot 6 starts at 2.0
    resumed.close_mission(-4.0 + 10.0)
    per = resumed.summary()["per_vehicle"]
    assert per["1"]["out_of_control"] == [[2.0, 3.0]]
    assert per["2"]["out_of_control"] == [[5.0, 5.5]]
    assert per["2"]["out_of_control_s"] == pytest.approx(2.0)   # 1 s before, 1 s after the resume


@pytest.mark.parametrize("flavour", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])
def test_the_flight_phase_goes_on_after_another_ground_station_ends_a_take_off(flavour):
    """Catches a CC waiting forever for a take-off that was cut short (the autopilot left the
    mode it runs in), and a take-off sent to a vehicle already off the ground (refused)."""
    fleet = ready_fleet(flavour)
    view = fleet.views[1]
    view.phase, view.armed, view.mode = Phase.TAKEOFF, True, flavour.takeoff_mode
    view.acks[M.MAV_CMD_NAV_TAKEOFF] = M.MAV_RESULT_ACCEPTED
    view.position = M.MAVLink_global_position_int_message(0, 0, 0, 0, 3000, 0, 0, 0, 0)
    assert fleet.fly(view, 1.0) == []                     # climbing
    view.mode = "POSCTL" if flavour is PX4 else "LOITER"
    fleet.fly(view, 2.0)
    restart = Phase.ARMING if flavour.arms_before_mission_mode else Phase.MODE
    assert view.phase is restart and M.MAV_CMD_NAV_TAKEOFF not in view.acks
    if restart is Phase.MODE:
        view.mode = flavour.mission_mode
    fleet.fly(view, 3.0)
    assert view.phase is Phase.TRANSIT                    # armed and at 3 m: position targets
    assert fleet.streams_position(view) and not fleet.streams_accel(view)


# --- before the run: the launcher -------------------------------------------------------------------------
def scenario_with(events: list[dict], **sil):
    data = scenario_to_dict(load_scenario(PAPER))
    data["events"] = events
    data["sil"].update(sil)
    return scenario_from_dict(data)


def test_a_gcs_mode_the_vehicles_do_not_fly_is_exit_2_before_any_process(tmp_path):
    rc, out, err = run_cli("sil", PAPER, "--out", str(tmp_path / "x"),
                           "--set", "events=[{at_s: 3, gcs_mode: {uav: 2, mode: AUTO.LOITER}}]")
    assert rc == 2 and out == "" and "Traceback" not in err
    [line] = err.strip().splitlines()
    assert line.startswith("sil: events[0].gcs_mode.mode: 'AUTO.LOITER' is not a mode of the "
                           "ardupilot vehicles"), line
    assert "STABILIZE, ALT_HOLD, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE" in line
    assert not (tmp_path / "x").exists()                  # refused before the run began


def test_vehicle_events_the_run_cannot_play_are_refused():
    px4 = scenario_with([{"at_s": 1, "gcs_mode": {"uav": 2, "mode": "AUTO.LOITER"}}], autopilot="px4")
    assert vehicle_event_refusal(px4, realtime=False) is None
    takeoff = scenario_with([{"at_s": 1, "during": "takeoff", "gcs_mode": {"uav": 2, "mode": "LOITER"}}])
    assert vehicle_event_refusal(takeoff, realtime=False) is None
    assert vehicle_event_refusal(takeoff, realtime=True).startswith("events[0].during: takeoff")
    wall = [{"uav": 3, "mavlink": "udpin:127.0.0.1:14550"}]
    external = scenario_with([{"at_s": 1, "vehicle_crash": {"uav": 3}}], vehicles=wall)
    assert vehicle_event_refusal(external, realtime=True).startswith(
        "events[0].vehicle_crash.uav: UAV_A 3 is an external autopilot (sil.vehicles[0]")
    link = scenario_with([{"at_s": 1, "command_outage": {"uav": 3}}], vehicles=wall)
    assert vehicle_event_refusal(link, realtime=True) is None


def test_px4_takes_mavros_names_of_its_auto_modes_and_ardupilot_only_its_own():
    assert [PX4.mode_named(n) for n in ("AUTO.LOITER", "AUTO.RTL", "LOITER", "POSCTL")] == \
        ["LOITER", "RTL", "LOITER", "POSCTL"]
    assert [PX4.mode_named(n) for n in ("AUTO.POSCTL", "AUTO.", "GUIDED", "MISSION")] == [None] * 4
    assert [ARDUPILOT.mode_named(n) for n in ("LOITER", "BRAKE", "AUTO", "OFFBOARD", "AUTO.LOITER")] == \
        ["LOITER", "BRAKE", None, None, None]

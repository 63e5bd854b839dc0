"""Issue 18, item 1: in every phase (mode, arming, take-off, transit, the mission, a flight flown
again in the mission) a vehicle that leaves the CC's control is re-engaged or declared lost
within sil.vehicle_lost_s, named in one line and counted; the flight phase never waits for
ever for it. In process: cc.fleet.Fleet is fed real MAVLink frames (HEARTBEAT,
GLOBAL_POSITION_INT, COMMAND_ACK packed by pymavlink as system 1 and parsed by the CC's own
receiver) from a small ArduCopter-like autopilot that obeys the frames the fleet sends (also
packed and parsed), on a clock the test moves (0.2 s per step, the CC's fleet step)."""
from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from cc.fleet import Fleet, Phase
from cc.flight_plan import FlightPlan
from scc.flavours.ardupilot import ARDUPILOT
from scc.mavlink.geodesy import Origin
from scc.mavlink.heartbeat import send_heartbeat
from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID
from scc.mavlink.node import Node
from tests.test_mavlink import parse

LOST_S, STEP_S, ALT_M, CLIMB_MPS, SPEED_MPS = 10.0, 0.2, 20.0, 2.5, 2.0
HP_NORTH_M = 30.0
"""The hovering point, north of where the vehicle takes off: a transit of 15 s."""
ORIGIN = Origin(47.0, 8.0, 400.0)


@dataclass
class Autopilot:
    """ArduCopter as the fleet sees it over MAVLink: GUIDED on DO_SET_MODE, armed on
    COMPONENT_ARM_DISARM, a climb on NAV_TAKEOFF (ACK accepted), GUIDED position targets obeyed
    at 2 m/s. The test breaks it: ``refuse`` (commands it ignores), ``ceiling_m`` (a stalled
    climb), ``silent`` (sends nothing), ``hold`` (another GCS keeps it in that mode)."""

    mode: str = "STABILIZE"
    armed: bool = False
    alt_m: float = 0.0
    north_m: float = 0.0
    target_north_m: float | None = None
    climbing: bool = False
    climb_mps: float = CLIMB_MPS
    ceiling_m: float = 1e9
    refuse: set = field(default_factory=set)
    silent: bool = False
    hold: str | None = None
    node: Node = field(default_factory=lambda: Node(1, 1))
    cc: Node = field(default_factory=lambda: Node(CC_SYSTEM_ID, CC_COMPONENT_ID))

    def frames(self) -> list:
        """This step's HEARTBEAT and GLOBAL_POSITION_INT (and ACKs), as the CC parses them."""
        f = ARDUPILOT
        send_heartbeat(self.node.mav, f.base_mode(self.mode, self.armed), f.custom_mode(self.mode),
                       M.MAV_STATE_ACTIVE, f.autopilot)
        lat, lon = ORIGIN.to_global_e7(self.north_m, 0.0)
        self.node.mav.global_position_int_send(0, lat, lon, 0, int(self.alt_m * 1000), 0, 0, 0, 0)
        data = self.node.take_bytes()
        return [] if self.silent else parse(data)

    def obey(self, builders) -> None:
        """Play what the fleet sent (its frame builders, packed and parsed as the link would)."""
        for build in builders:
            build(self.cc.mav)
        for msg in parse(self.cc.take_bytes()):
            if self.silent:
                continue
            kind = msg.get_type()
            if kind == "COMMAND_LONG" and msg.command not in self.refuse:
                self._command(msg)
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT" and self.mode == "GUIDED" and self.armed:
                self.target_north_m = ORIGIN.to_local_e7(msg.lat_int, msg.lon_int)[0]
                self.alt_m = msg.alt

    def _command(self, msg) -> None:
        if msg.command == M.MAV_CMD_DO_SET_MODE:
            mode = ARDUPILOT.decode_command(int(msg.param1), int(msg.param2), int(msg.param3))
            self.mode = self.hold or mode
        elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = self.mode == "GUIDED" and msg.param1 == 1
        elif msg.command == M.MAV_CMD_NAV_TAKEOFF and self.armed:
            self.climbing = True
            self.node.mav.command_ack_send(M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_ACCEPTED)

    def fly(self, dt: float) -> None:
        if self.mode != "GUIDED" or not self.armed:
            return
        if self.target_north_m is not None:
            step = max(-SPEED_MPS * dt, min(SPEED_MPS * dt, self.target_north_m - self.north_m))
            self.north_m += step
        elif self.climbing:
            self.alt_m = min(self.alt_m + self.climb_mps * dt, ALT_M, self.ceiling_m)


def new_fleet(lines: list) -> Fleet:
    return Fleet(1, FlightPlan(ORIGIN, [(HP_NORTH_M, 0.0)], ALT_M, 1.0), lost_s=LOST_S,
                 report=lines.append)


def run(fleet: Fleet, ap: Autopilot, t0: float, t1: float, until=lambda view: False) -> float:
    """Steps of the fleet from t0 to t1 (the CC's clock and the wall clock alike), each with the
    vehicle's frames in first and the position target the CC's stream sends in transit; the
    time it stopped at (``until`` held, or t1)."""
    view, t = fleet.views[1], t0
    while t < t1 - 1e-9:
        t = round(t + STEP_S, 6)
        ap.fly(STEP_S)
        for msg in ap.frames():
            fleet.on_message(1, msg, t)
        sent = fleet.step(view, t, t)
        if fleet.streams_position(view):
            sent.append(fleet.plan.position_target(1, 1, int(t * 1000)))
        ap.obey(sent)
        if until(view):
            break
    return t


def phase_is(phase: Phase):
    return lambda view: view.phase is phase


def lost(view) -> bool:
    return view.lost


def test_a_sound_vehicle_flies_the_phase_and_a_slow_steady_climb_is_not_a_loss():
    """Catches a loss rule that is a time limit per phase (a climb longer than vehicle_lost_s is
    progress, not a stall)."""
    lines: list = []
    fleet, ap = new_fleet(lines), Autopilot(climb_mps=0.2)     # 100 s to 20 m
    t = run(fleet, ap, 0.0, 200.0, until=phase_is(Phase.READY))
    assert fleet.views[1].phase is Phase.READY and t > 90.0   # 19 m is at altitude
    assert lines == [] and fleet.summary()["vehicles_lost"] == 0


@pytest.mark.parametrize("case", ["mode refused", "arming refused", "stalled climb"])
def test_a_flight_phase_that_makes_no_progress_is_lost_within_vehicle_lost_s(case):
    """Catches a flight phase waiting for ever (until sil.flight_timeout_s) for a vehicle whose
    autopilot refuses GUIDED or arming, or whose climb stops short of the altitude."""
    lines: list = []
    fleet = new_fleet(lines)
    ap = Autopilot(refuse={"mode refused": {M.MAV_CMD_DO_SET_MODE},
                           "arming refused": {M.MAV_CMD_COMPONENT_ARM_DISARM}}.get(case, set()),
                   ceiling_m=8.0 if case == "stalled climb" else 1e9)
    stuck_at = {"mode refused": 0.0, "arming refused": 0.2, "stalled climb": 0.6 + 8.0 / CLIMB_MPS}
    t = run(fleet, ap, 0.0, 60.0, until=lost)
    view = fleet.views[1]
    assert view.lost and view.losses == 1, view
    assert t - stuck_at[case] == pytest.approx(LOST_S, abs=1.0)
    phase = {"mode refused": "mode", "arming refused": "arming", "stalled climb": "takeoff"}[case]
    assert len(lines) == 1 and lines[0].startswith("cc: UAV_A 1 lost: no progress for ")
    assert f" in {phase} (" in lines[0]
    assert fleet.all_ready()                        # the flight phase waits no longer for it
    summary = fleet.summary()
    assert summary["vehicles_lost"] == 1 and summary["per_vehicle"]["1"]["losses"] == 1
    run(fleet, ap, t, t + 30.0)                     # still tried, counted once
    assert view.losses == 1 and len(lines) == 1


@pytest.mark.parametrize("when", ["take-off", "transit"])
def test_a_disarm_in_take_off_or_transit_arms_it_again_and_the_phase_completes(when):
    """Catches a CC that waits in take-off (or transit) for a vehicle that was disarmed there:
    it must arm it again (and take off again), not wait for ever."""
    lines: list = []
    fleet, ap = new_fleet(lines), Autopilot()
    t = run(fleet, ap, 0.0, 30.0, until=phase_is(Phase.TAKEOFF if when == "take-off" else Phase.TRANSIT))
    if when == "take-off":
        t = run(fleet, ap, t, t + 2.0)              # climbing
    ap.armed, ap.climbing, ap.alt_m, ap.target_north_m = False, False, 0.0, None  # landed
    t = run(fleet, ap, t, t + 40.0, until=phase_is(Phase.READY))
    assert fleet.views[1].phase is Phase.READY and ap.armed
    assert lines == [] and fleet.views[1].losses == 0


@pytest.mark.parametrize("held", [False, True])
def test_a_mode_change_in_transit_is_re_engaged_or_lost(held):
    """Another ground station switches the vehicle to LOITER in transit: the CC sets GUIDED again
    and it arrives; if that station keeps it in LOITER it is lost within vehicle_lost_s."""
    lines: list = []
    fleet, ap = new_fleet(lines), Autopilot()
    t = run(fleet, ap, 0.0, 30.0, until=phase_is(Phase.TRANSIT))
    t = run(fleet, ap, t, t + 3.0)                   # on its way
    ap.mode, ap.hold = "LOITER", "LOITER" if held else None
    t0 = t
    t = run(fleet, ap, t, t + 30.0, until=lambda v: v.phase is Phase.READY or v.lost)
    view = fleet.views[1]
    if held:
        assert view.lost and t - t0 == pytest.approx(LOST_S, abs=1.0)
        assert len(lines) == 1 and " in transit (mode LOITER, armed)" in lines[0]
    else:
        assert view.phase is Phase.READY and not view.lost and lines == []


@pytest.mark.parametrize("phase", [Phase.ARMING, Phase.TAKEOFF, Phase.TRANSIT, Phase.READY])
def test_a_vehicle_silent_in_any_phase_is_lost_within_vehicle_lost_s_and_named(phase):
    """Catches silence noticed only in the mission (the flight phase used to wait for ever), and
    a loss that is counted but never said."""
    lines: list = []
    fleet, ap = new_fleet(lines), Autopilot()
    t = run(fleet, ap, 0.0, 60.0, until=phase_is(phase))
    assert fleet.views[1].phase is phase
    ap.silent = True
    t0 = t
    t = run(fleet, ap, t, t + 30.0, until=lost)
    assert fleet.views[1].lost and t - t0 == pytest.approx(LOST_S, abs=0.5)
    assert len(lines) == 1 and lines[0].startswith("cc: UAV_A 1 lost: silent for 1")
    assert f" in {phase.value} (" in lines[0]
    assert fleet.summary()["vehicles_lost"] == 1


def test_a_vehicle_flown_again_in_the_mission_whose_arming_is_refused_is_lost():
    """Catches the mission watch forgetting a vehicle it sent back to the flight phase (a
    disarmed one: a rebooted autopilot) - before, no loss was ever declared there."""
    lines: list = []
    fleet, ap = new_fleet(lines), Autopilot()
    t = run(fleet, ap, 0.0, 60.0, until=phase_is(Phase.READY))
    fleet.start_mission(zero=t)
    ap.mode, ap.armed, ap.climbing, ap.alt_m = "STABILIZE", False, False, 0.0   # rebooted
    ap.target_north_m = None
    ap.refuse = {M.MAV_CMD_COMPONENT_ARM_DISARM}
    t0 = t
    t = run(fleet, ap, t, t + 40.0, until=lost)
    view = fleet.views[1]
    assert view.lost and view.takeovers == 1 and view.phase is Phase.ARMING
    assert t - t0 == pytest.approx(LOST_S, abs=1.0)
    assert len(lines) == 1 and " in arming (mode GUIDED, disarmed)" in lines[0]
    ap.refuse = set()                                # the autopilot arms after all
    t = run(fleet, ap, t, t + 60.0, until=phase_is(Phase.READY))
    assert view.phase is Phase.READY and not view.lost and view.reengagements == 1
    assert view.losses == 1 and view.out_of_control[-1][1] is not None

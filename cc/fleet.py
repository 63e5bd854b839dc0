"""The vehicles as the CC sees them over standard MAVLink, and how it brings them into the mission.

For each UAV_A (one per link, whatever its system id) the CC follows the autopilot's HEARTBEAT
(flavour from its ``autopilot`` field, flight mode, armed state, system status) and its
GLOBAL_POSITION_INT, and drives it with standard commands only, the way a ground station
drives ArduCopter or PX4:

Flight phase, before slot 0 (:class:`FlightPlan`)
    ArduCopter (https://ardupilot.org/dev/docs/copter-commands-in-guided-mode.html): GUIDED,
    arm, MAV_CMD_NAV_TAKEOFF to the scenario altitude, then position targets
    (SET_POSITION_TARGET_GLOBAL_INT) to the hovering point. PX4
    (https://docs.px4.io/main/en/flight_modes/offboard.html): arm, MAV_CMD_NAV_TAKEOFF, then
    position targets streamed *before* switching to OFFBOARD, as PX4 requires. The vehicle is
    ready when it hovers within ``sil.arrival_tolerance_m`` of its hovering point. This is the
    only time the CC reads an autopilot's own position: the slot loop's state comes from the
    ranging reports alone (eq. 4-9).

Mission watch (:meth:`Fleet.watch`)
    A vehicle that leaves the CC's mode (a failsafe, a pilot or another ground station) is
    re-engaged: the mode is set again (setpoints keep streaming, so PX4 accepts OFFBOARD), and
    a vehicle found disarmed flies the flight phase again. A vehicle that is not back in
    control, or silent, for ``sil.vehicle_lost_s`` is reported lost. Failsafes,
    re-engagements, losses and the time out of control are counted per vehicle, with the
    intervals it was out of control on the mission clock (:meth:`Fleet.start_mission`).

Lost in every phase
    A vehicle flying the flight phase (before slot 0, or again in the mission) is lost when it
    is silent for ``sil.vehicle_lost_s`` (wall time, as in the mission) or makes no progress
    for that long on the CC's clock: progress is a phase further than it has been in this
    flight (mode, arming, take-off, transit; a take-off started again is not), or, in that
    phase, PROGRESS_M nearer its goal (the altitude in take-off, the hovering point in transit)
    than at the last progress or since it fell back. A vehicle disarmed in take-off or transit (landed, a pilot, another ground
    station) is armed again. A loss is named in one line (``report``) and counted; the CC
    goes on trying, and the flight phase does not wait for a lost vehicle
    (:meth:`Fleet.all_ready`), so a run never waits for ever for one.

Clocks
    ``now`` is the CC's clock (:meth:`cc.clock.SilClock.now`: sim time since the flight phase
    began in lockstep, wall time since the CC started in real time); the intervals out of
    control are on the mission clock, seconds from slot 0's start (the time base of a
    scenario's mission events): ``now`` minus where slot 0 starts on it, which the watch learns
    only when the mission starts. What it stamps before (a vehicle taken over in the flight
    phase, or while a resumed CC settles) is moved onto the mission clock then.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc import flavours
from scc.flavours import Flavour
from scc.mavlink.ids import SENSING_COMPONENT_ID, Message

from .flight_plan import FlightPlan, arm, set_mode
from .links import FrameBuilder

RETRY_S = 1.0
"""How often an unanswered command of the flight phase or of a re-engagement is sent again."""

PROGRESS_M = 0.5
"""In the same flight phase, this much nearer its goal (the altitude in take-off, the hovering
point in transit) is progress."""

_FAILSAFE_STATES = (mavlink2.MAV_STATE_CRITICAL, mavlink2.MAV_STATE_EMERGENCY)


WAITING_LISTED = 8
"""How many vehicles a flight-phase message names (the rest are counted)."""


class Phase(str, Enum):
    """Where a vehicle is in the CC's procedure."""

    CONNECTING = "connecting"      # no HEARTBEAT yet
    MODE = "mode"                  # ArduCopter: asking for GUIDED before arming
    ARMING = "arming"
    TAKEOFF = "takeoff"
    TRANSIT = "transit"            # position targets to the hovering point
    READY = "ready"                # hovering at its point, in the CC's mode
    REENGAGING = "reengaging"      # left the CC's mode during the mission


FLIGHT_ORDER = (Phase.MODE, Phase.ARMING, Phase.TAKEOFF, Phase.TRANSIT)
"""The flight phase's steps in order: a step further than a flight has been is progress."""


class FleetError(RuntimeError):
    """A vehicle cannot be brought into the mission; the message names it and why."""


@dataclass
class VehicleView:
    """Everything the CC knows of the vehicle on link ``uav``."""

    uav: int
    expected_sysid: int | None = None
    sysid: int | None = None
    flavour: Flavour | None = None
    mode: str = ""
    armed: bool = False
    status: int = 0
    last_heartbeat: float = -math.inf
    position: Message | None = None        # latest GLOBAL_POSITION_INT
    phase: Phase = Phase.CONNECTING
    phase_since: float = 0.0
    last_try: float = -math.inf
    acks: dict[int, int] = field(default_factory=dict)   # command -> latest MAV_RESULT
    refusals: list[str] = field(default_factory=list)     # STATUSTEXTs while being refused
    takeoff_seen: bool = False             # in the take-off's mode since the phase began
    # the progress of the current flight (see "Lost in every phase")
    best_step: int = -1                    # furthest FLIGHT_ORDER index reached
    ref_gap_m: float = math.inf            # how far from that step's goal at the last progress
    progress_at: float = 0.0               # when it last made progress (CC's clock)
    # mission bookkeeping
    failsafes: int = 0
    takeovers: int = 0
    reengagements: int = 0
    losses: int = 0
    lost: bool = False
    out_since: float | None = None
    out_of_control_s: float = 0.0
    out_of_control: list[list] = field(default_factory=list)
    """[[from_s, to_s], ...] on the mission clock; the interval still open has to_s None."""

    MISSION_COUNTERS = ("failsafes", "takeovers", "reengagements", "losses", "lost", "out_of_control_s")

    def mission_record(self, now: float) -> dict:
        """The mission bookkeeping as a checkpoint keeps it (time out of control so far as
        ``out_for_s``: the CC's clock does not survive a restart; the intervals are on the
        mission clock, which does)."""
        rec = {name: getattr(self, name) for name in self.MISSION_COUNTERS}
        rec["out_for_s"] = None if self.out_since is None else now - self.out_since
        rec["out_of_control"] = [list(span) for span in self.out_of_control]
        return rec

    def restore_mission(self, rec: dict, now: float) -> None:
        """Take back what :meth:`mission_record` kept, on the clock ``now``."""
        for name in self.MISSION_COUNTERS:
            setattr(self, name, rec.get(name, getattr(self, name)))
        if rec.get("out_for_s") is not None:
            self.out_since = now - rec["out_for_s"]
        self.out_of_control = [list(span) for span in rec.get("out_of_control", [])]

    @property
    def in_control(self) -> bool:
        """Armed and in the flavour's mission mode (GUIDED / OFFBOARD)."""
        return self.flavour is not None and self.armed and self.mode == self.flavour.mission_mode

    def summary(self) -> dict:
        return {"sysid": self.sysid, "autopilot": self.flavour.name if self.flavour else None,
                "mode": self.mode, "armed": self.armed, "phase": self.phase.value,
                "failsafes": self.failsafes, "takeovers": self.takeovers,
                "reengagements": self.reengagements, "losses": self.losses,
                "out_of_control_s": round(self.out_of_control_s, 3),
                "out_of_control": [[round(a, 3), None if b is None else round(b, 3)]
                                   for a, b in self.out_of_control]}


class Fleet:
    """Every vehicle's view, the flight phase and the mission watch (transport-free)."""

    def __init__(self, n_uav: int, plan: FlightPlan, lost_s: float,
                 expected_sysids: dict[int, int] | None = None,
                 report: Callable[[str], None] = lambda line: None) -> None:
        """``report`` takes the one line naming a vehicle lost (the CC prints it)."""
        self.plan, self.lost_s, self.report = plan, lost_s, report
        self.views = {j: VehicleView(j, (expected_sysids or {}).get(j)) for j in range(1, n_uav + 1)}
        self.mission_zero: float | None = None
        """Where slot 0 starts on the clock ``now`` (None until the mission starts)."""
        self._unplaced: list[tuple[list, int]] = []   # stamps still on the clock ``now``

    def rejoin(self, j: int, rec: dict, now: float) -> None:
        """A resumed CC takes vehicle j back with what its checkpoint kept (``rec``, of
        :meth:`VehicleView.mission_record`): ready, or still being re-engaged if it was out of
        control then (so that its getting back closes that interval, and its leaving is not
        counted twice)."""
        view = self.views[j]
        view.restore_mission(rec, now)
        self._enter(view, Phase.READY if view.out_since is None else Phase.REENGAGING, now)

    # --- the mission clock -------------------------------------------------------------------
    def start_mission(self, zero: float) -> None:
        """Slot 0 starts at ``zero`` on the clock ``now``: the intervals' stamps taken before
        move onto the mission clock, later ones are taken on it."""
        for span, k in self._unplaced:
            span[k] -= zero
        self._unplaced.clear()
        self.mission_zero = zero

    def _stamp(self, span: list, k: int, now: float) -> None:
        """Interval ``span``'s start (k = 0) or end (k = 1) at ``now``, on the mission clock."""
        if self.mission_zero is None:
            span[k] = now
            self._unplaced.append((span, k))
        else:
            span[k] = now - self.mission_zero

    def _out(self, view: VehicleView, now: float) -> None:
        """The vehicle leaves the CC's control at ``now``."""
        view.out_since = now
        span: list = [None, None]
        view.out_of_control.append(span)
        self._stamp(span, 0, now)

    def _back(self, view: VehicleView, now: float) -> None:
        """The vehicle's time out of control ends at ``now``."""
        view.out_of_control_s += now - view.out_since
        view.out_since = None
        if view.out_of_control and view.out_of_control[-1][1] is None:
            self._stamp(view.out_of_control[-1], 1, now)

    # --- what the vehicles say -------------------------------------------------------------
    def on_message(self, j: int, msg: Message, now: float) -> None:
        """Take one message from link j's autopilot (the payload's are not for the fleet)."""
        view = self.views[j]
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._on_heartbeat(view, msg, now)
        elif kind == "GLOBAL_POSITION_INT":
            view.position = msg
        elif kind == "COMMAND_ACK":
            view.acks[msg.command] = msg.result

    def _on_heartbeat(self, view: VehicleView, msg: Message, now: float) -> None:
        if msg.type == mavlink2.MAV_TYPE_GCS or msg.get_srcComponent() == SENSING_COMPONENT_ID:
            return
        flavour = flavours.of_autopilot(msg.autopilot)
        if flavour is None:
            known = ", ".join(f"{flavours.flavour(n).autopilot} ({n})" for n in flavours.names())
            raise FleetError(f"UAV_A {view.uav}: autopilot {msg.autopilot} (MAV_AUTOPILOT) is "
                             f"none of the known flavours: {known}")
        sysid = msg.get_srcSystem()
        if view.expected_sysid is not None and sysid != view.expected_sysid:
            raise FleetError(f"UAV_A {view.uav}: HEARTBEAT from system {sysid}, but sil.vehicles "
                             f"says its system id is {view.expected_sysid}")
        view.sysid, view.flavour = sysid, flavour
        view.mode = flavour.name_of(msg.custom_mode, msg.base_mode)
        view.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        view.status = msg.system_status
        view.last_heartbeat = now
        if view.phase is Phase.CONNECTING:
            self._enter(view, Phase.ARMING if flavour.arms_before_mission_mode
                        or view.mode == flavour.mission_mode else Phase.MODE, now)
            self._start_flight(view, now)

    # --- flight phase ----------------------------------------------------------------------
    @staticmethod
    def _enter(view: VehicleView, phase: Phase, now: float) -> None:
        view.phase, view.phase_since, view.last_try = phase, now, -math.inf
        view.takeoff_seen = False

    def _due(self, view: VehicleView, now: float) -> bool:
        if now - view.last_try < RETRY_S:
            return False
        view.last_try = now
        return True

    def fly(self, view: VehicleView, now: float) -> list[FrameBuilder]:
        """One step of the flight phase of ``view``: the commands to send now."""
        f, plan = view.flavour, self.plan
        if view.phase is Phase.MODE:
            if view.mode == f.mission_mode:
                self._enter(view, Phase.ARMING, now)
            elif self._due(view, now):
                return [set_mode(view, f.mission_mode)]
        if view.phase is Phase.ARMING:
            if view.armed:
                up = plan.at_altitude(view.position) or plan.airborne(view.position)
                self._enter(view, Phase.TRANSIT if up else Phase.TAKEOFF, now)
            elif not f.arms_before_mission_mode and view.mode != f.mission_mode:
                self._enter(view, Phase.MODE, now)        # another ground station changed it
            elif self._due(view, now):
                return [arm(view)]
        if view.phase in (Phase.TAKEOFF, Phase.TRANSIT) and not view.armed:
            self._restart_flight(view, now)             # disarmed: landed, a pilot, another GCS
            return self.fly(view, now)
        if view.phase is Phase.TAKEOFF:
            if plan.at_altitude(view.position):
                self._enter(view, Phase.TRANSIT, now)
            elif self._takeoff_interrupted(view):       # start the phase again (no take-off
                self._restart_flight(view, now)         # once it is in the air)
            elif self._due(view, now) and view.acks.get(mavlink2.MAV_CMD_NAV_TAKEOFF) != 0:
                return [plan.takeoff(view)]
        if view.phase is Phase.TRANSIT:
            if view.mode == f.mission_mode and plan.arrived(view.uav, view.position):
                self._enter(view, Phase.READY, now)
                self._back_in_control(view, now)
            elif self._due(view, now):
                if view.mode != f.mission_mode and f.mission_mode_ready(now - view.phase_since):
                    return [set_mode(view, f.mission_mode)]
        return []

    def _restart_flight(self, view: VehicleView, now: float) -> None:
        """The flight phase from its first step again (the take-off's answer forgotten); not
        progress: the flight's furthest step stays what it was."""
        view.acks.pop(mavlink2.MAV_CMD_NAV_TAKEOFF, None)
        self._enter(view, Phase.ARMING if view.flavour.arms_before_mission_mode else Phase.MODE, now)

    @staticmethod
    def _start_flight(view: VehicleView, now: float) -> None:
        """A new flight (the first, or the mission's after a disarm): its progress from here."""
        view.best_step, view.ref_gap_m, view.progress_at = -1, math.inf, now

    def _goal_gap_m(self, view: VehicleView) -> float:
        """How far the vehicle is from its step's goal: the altitude in take-off, the hovering
        point (3-D) in transit; 0 in the steps that have no distance."""
        pos = view.position
        if view.phase not in (Phase.TAKEOFF, Phase.TRANSIT):
            return 0.0
        if pos is None:
            return math.inf
        height = pos.relative_alt / 1000.0
        if view.phase is Phase.TAKEOFF:
            return self.plan.altitude_m - height
        north, east = self.plan.origin.to_local_e7(pos.lat, pos.lon)
        hp_n, hp_e = self.plan.hps[view.uav - 1]
        return math.hypot(north - hp_n, east - hp_e, height - self.plan.altitude_m)

    def _stalled_s(self, view: VehicleView, now: float) -> float:
        """Take this step's progress; how long the flight has made none."""
        step, gap = FLIGHT_ORDER.index(view.phase), self._goal_gap_m(view)
        if step > view.best_step or (step == view.best_step and gap <= view.ref_gap_m - PROGRESS_M):
            view.best_step, view.ref_gap_m, view.progress_at = step, gap, now
        elif step == view.best_step and gap > view.ref_gap_m:
            view.ref_gap_m = gap        # it fell back (a reboot's fall): climbing again is progress
        return now - view.progress_at

    def _watch_flight(self, view: VehicleView, now: float, wall: float) -> None:
        """A vehicle flying the flight phase: lost when silent or making no progress too long."""
        silent = wall - view.last_heartbeat
        if silent > self.lost_s:
            self._lose(view, now, f"silent for {silent:.1f} s (wall)")
            return
        stalled = self._stalled_s(view, now)
        if stalled > self.lost_s:
            self._lose(view, now, f"no progress for {stalled:.1f} s")

    def _lose(self, view: VehicleView, now: float, why: str) -> None:
        """Declare the vehicle lost (once until it is back in control): counted, one line naming
        it, and, in the flight phase, its time out of control from now (a ready vehicle that
        went silent is out of control only once its HEARTBEAT says so)."""
        if view.lost:
            return
        view.lost = True
        view.losses += 1
        if view.out_since is None and view.phase is not Phase.READY:
            self._out(view, now)
        self.report(f"cc: UAV_A {view.uav} lost: {why} in {view.phase.value} "
                    f"({self._state(view)})")

    @staticmethod
    def _state(view: VehicleView) -> str:
        return f"mode {view.mode or '?'}, {'armed' if view.armed else 'disarmed'}"

    @staticmethod
    def _takeoff_interrupted(view: VehicleView) -> bool:
        """The take-off cannot go on: the vehicle is not in the mode it runs in (ArduCopter's
        runs in GUIDED only, PX4's AUTO.TAKEOFF was entered and left before the height):
        another ground station or a pilot changed the mode."""
        f = view.flavour
        if view.mode == f.takeoff_mode:
            view.takeoff_seen = True
            return False
        return view.takeoff_seen or not f.takeoff_switches_mode

    def step(self, view: VehicleView, now: float, wall: float) -> list[FrameBuilder]:
        """The commands to send now: the flight phase, or the mission watch once ready."""
        if view.phase in (Phase.READY, Phase.REENGAGING):
            return self.watch(view, now, wall)
        if view.phase is Phase.CONNECTING:
            return []
        commands = self.fly(view, now)
        if view.phase is not Phase.READY:
            self._watch_flight(view, now, wall)
        return commands

    def streams_position(self, view: VehicleView) -> bool:
        """Does the vehicle need position targets now (transit, or re-flying the phase)?"""
        return view.phase is Phase.TRANSIT

    def streams_accel(self, view: VehicleView) -> bool:
        """May the vehicle be streamed the mission's acceleration targets: it is the mission's
        (ready, or being put back into the mission mode), not flying the flight phase again. A
        target would end ArduCopter's GUIDED take-off at once (a new target ends it), so a
        vehicle re-flown during the mission is streamed nothing until its transit, as in the
        flight phase."""
        return view.phase in (Phase.READY, Phase.REENGAGING)

    def all_ready(self) -> bool:
        """Every vehicle ready, or lost (the flight phase waits no longer for those: the CC
        goes on flying them, in the mission too)."""
        return all(v.phase is Phase.READY or v.lost for v in self.views.values())

    def waiting_for(self) -> str:
        """The vehicles not ready yet and where they are (for a time-out message)."""
        waiting = [f"UAV_A {v.uav} {v.phase.value}{', lost' if v.lost else ''} ({self._state(v)})"
                   for v in self.views.values() if v.phase is not Phase.READY]
        more = len(waiting) - WAITING_LISTED
        return ", ".join(waiting[:WAITING_LISTED]) + (f" and {more} more" if more > 0 else "")

    # --- mission watch -----------------------------------------------------------------------
    def watch(self, view: VehicleView, now: float, wall: float) -> list[FrameBuilder]:
        """During the mission: notice a vehicle leaving the CC's mode, re-engage it, report it
        lost. ``now`` is the mission clock (sim time in lockstep), ``wall`` the wall clock."""
        silent = wall - view.last_heartbeat > self.lost_s
        if view.phase is Phase.READY and not view.in_control:
            if view.status in _FAILSAFE_STATES:
                view.failsafes += 1
            else:
                view.takeovers += 1
            self._out(view, now)
            self._enter(view, Phase.REENGAGING, now)
        if view.phase is Phase.REENGAGING and view.in_control:
            self._enter(view, Phase.READY, now)
            self._back_in_control(view, now)
        if silent:
            self._lose(view, now, f"silent for {wall - view.last_heartbeat:.1f} s (wall)")
        elif view.out_since is not None and now - view.out_since > self.lost_s:
            self._lose(view, now, f"out of control for {now - view.out_since:.1f} s")
        if view.phase is Phase.REENGAGING and not silent:
            if not view.armed:                      # landed or disarmed: fly the phase again
                view.acks.clear()                   # (a restarted autopilot acknowledged nothing)
                self._enter(view, Phase.ARMING if view.flavour.arms_before_mission_mode else Phase.MODE,
                            now)
                self._start_flight(view, now)
                return self.fly(view, now)
            if self._due(view, now):
                return [set_mode(view, view.flavour.mission_mode)]
        return []

    def _back_in_control(self, view: VehicleView, now: float) -> None:
        if view.out_since is None:
            return
        view.reengagements += 1
        self._back(view, now)
        view.lost = False

    def close_mission(self, now: float) -> None:
        """End of the run (``now``: its end on the CC's clock): count the time still out of
        control and close its interval there."""
        for view in self.views.values():
            if view.out_since is not None:
                self._back(view, now)

    def summary(self) -> dict:
        views = self.views.values()
        return {"failsafes": sum(v.failsafes for v in views),
                "takeovers": sum(v.takeovers for v in views),
                "reengagements": sum(v.reengagements for v in views),
                "vehicles_lost": sum(1 for v in views if v.losses),
                "out_of_control_s": round(sum(v.out_of_control_s for v in views), 3),
                "per_vehicle": {str(v.uav): v.summary() for v in views}}

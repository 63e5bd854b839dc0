"""What the CC asks of its fleet over the links outside the slot round: the telemetry it wants
when the vehicles connect and from slot 0 on, the flight phase's and the mission watch's steps,
lockstep's per-slot HEARTBEAT poll of external autopilots and the flight phase's refresh, the
hold at the mission's end, and the flight phase's progress line. The fleet's state is :mod:`cc.fleet`'s, the frames
:mod:`cc.flight_plan`'s; here is when they are sent and what is awaited."""
from __future__ import annotations

import sys

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.bus.session import Bus
from scc.config import Sil
from scc.node import ProcessError, flight_report, timed_out

from .clock import SilClock
from .fleet import Fleet, Phase
from .flight_plan import message_interval, request_message, set_mode
from .links import VehicleLinks, together

FLIGHT_REPORT_S = 10.0
"""How often the CC says on stderr which vehicles the flight phase still waits for ..."""
FLIGHT_PROGRESS_S = 0.5
"""... and, at most this often, whenever the number of ready vehicles changed (the launcher's
progress display reads these lines, :func:`scc.node.flight_report`)."""
POSITION_STREAM_S = 0.2
"""Real time: the GLOBAL_POSITION_INT interval the CC asks for during the flight phase ..."""
POSITION_REPORTS_PER_S = 500.0
"""... or longer, so that the whole fleet sends at most this many position reports per second
(a 500-vehicle fleet at 5 Hz would put 2500 a second on the radio)."""
MISSION_THINNED = (mavlink2.MAVLINK_MSG_ID_SYS_STATUS, mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                   mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                   mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
"""The streams sil.mission_telemetry_interval_s slows down during the slots."""
GROUND_TRUTH_INTERVAL_S = 0.1
"""How often the CC asks an external SITL for its ground truth (the flavour's truth_msg_id)."""
END_MISSION_WAIT_S = 5.0
REFRESH_WAIT_S = 1.0
"""Lockstep flight phase: how long a round of ticks waits for a vehicle's answers (see
:meth:`FleetCommands.refresh`)."""


class FleetCommands:
    """The CC's requests and commands to the whole fleet over ``links``, paced by ``clock``."""

    def __init__(self, links: VehicleLinks, fleet: Fleet, clock: SilClock, sil: Sil, bus: Bus) -> None:
        self.links, self.fleet, self.clock, self.sil, self.bus = links, fleet, clock, sil, bus
        self.external_autopilots = {v.uav for v in sil.vehicles if v.mavlink and v.clock == "wall"}
        self.unanswered: dict[int, float] = {}   # flight phase: since when (wall) a vehicle is silent
        self.last_report = clock.wall()
        self.reported_ready: int | None = None   # ready vehicles in the last flight report

    # ---- connect -----------------------------------------------------------------------------
    def connect(self) -> None:
        """Wait for every vehicle's HEARTBEAT; ask for position telemetry for the flight."""
        views = self.fleet.views
        self.clock.pump(self.sil.connect_timeout_s, "a HEARTBEAT from every UAV_A",
                        lambda: all(v.flavour is not None for v in views.values()))
        with self.links.bundle():
            if self.clock.streams_positions:
                for j, view in views.items():
                    self.links.send(j, message_interval(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                                        self.position_interval_s()))
            for j in self.external_autopilots:  # their SITL's ground truth, for the bridge's tap
                view = views[j]
                self.links.send(j, message_interval(view, view.flavour.truth_msg_id,
                                                    GROUND_TRUTH_INTERVAL_S))

    def position_interval_s(self) -> float:
        """The GLOBAL_POSITION_INT interval of the flight phase (see POSITION_REPORTS_PER_S)."""
        return max(POSITION_STREAM_S, len(self.fleet.views) / POSITION_REPORTS_PER_S)

    def thin_telemetry(self) -> None:
        """From slot 0 the CC needs only HEARTBEAT (the mission watch) from a vehicle: with
        ``sil.mission_telemetry_interval_s`` set it asks each for its status and position
        streams at that interval (the caller leaves them alone when a ground station watches)."""
        interval = self.sil.mission_telemetry_interval_s
        if interval is None:
            return
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                if view.sysid is not None:               # the five requests in one datagram
                    self.links.send(j, together(*(message_interval(view, msg_id, interval)
                                                  for msg_id in MISSION_THINNED)))
        self.clock.settle()

    # ---- the flight phase and the watch ----------------------------------------------------------
    def step(self) -> None:
        """One step of every vehicle's flight phase or mission watch."""
        now, wall = self.clock.now(), self.clock.wall()
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                for build in self.fleet.step(view, now, wall):
                    self.links.send(j, build)

    def refresh(self) -> None:
        """Lockstep: ask every vehicle not ready for its HEARTBEAT and position, wait for both,
        at most REFRESH_WAIT_S: an autopilot that does not answer may be rebooting, and only
        the ticks that go on without it move its sim time to the end of its reboot. A vehicle
        declared lost (:mod:`cc.fleet`) is asked, not awaited; one silent for
        ``sil.lockstep_timeout_s`` of wall time before that ends the run, named, as a wait that
        long did."""
        want = {j: v for j, v in self.fleet.views.items() if v.phase is not Phase.READY}
        seen = {j: (v.last_heartbeat, id(v.position)) for j, v in want.items()}
        with self.links.bundle():
            for j, view in want.items():
                self.links.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
                self.links.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))

        def answered(j: int, v) -> bool:
            return v.last_heartbeat != seen[j][0] and id(v.position) != seen[j][1]
        awaited = {j: v for j, v in want.items() if not v.lost}     # a lost one is asked, not awaited
        timeout = self.sil.lockstep_timeout_s
        try:
            self.clock.pump(REFRESH_WAIT_S, "", lambda: all(answered(j, v) for j, v in awaited.items()))
        except ProcessError:
            pass
        wall = self.clock.wall()
        for j, view in awaited.items():
            if answered(j, view):
                self.unanswered.pop(j, None)
            elif wall - self.unanswered.setdefault(j, wall - REFRESH_WAIT_S) >= timeout:
                raise timed_out(timeout, f"UAV_A {j}'s HEARTBEAT and GLOBAL_POSITION_INT answers",
                                self.bus)

    def poll_heartbeats(self) -> None:
        """Lockstep, each slot: ask every external autopilot for its HEARTBEAT, so the mission
        watch sees a mode change within a slot of sim time however fast the run goes (their
        HEARTBEATs come on their own clock). The project's vehicles send theirs on sim time in
        lockstep, once a slot in their answer to its steps
        (``uav_sim.vehicle.SimVehicle.sim_heartbeat``): they are not asked."""
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                if j in self.external_autopilots:
                    self.links.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
                if view.phase not in (Phase.READY, Phase.REENGAGING, Phase.CONNECTING):
                    # flying the phase again (a restarted vehicle): where it is, for the next step
                    self.links.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))

    # ---- the end ----------------------------------------------------------------------------------
    def hold(self) -> None:
        """Leave every vehicle hovering in its flavour's hold mode (LOITER / AUTO.LOITER), as a
        ground station would, and wait (a few seconds at most) until they say they are."""
        views = {j: v for j, v in self.fleet.views.items() if v.flavour is not None and v.sysid is not None}
        with self.links.bundle():
            for j, view in views.items():
                self.links.send(j, set_mode(view, view.flavour.hold_mode))
                self.links.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
        try:
            self.clock.pump(END_MISSION_WAIT_S, "",
                            lambda: all(v.mode == v.flavour.hold_mode for v in views.values()))
        except ProcessError:
            held = sum(v.mode == v.flavour.hold_mode for v in views.values())
            print(f"cc: {held} of {len(views)} vehicles confirmed their hold mode at the end",
                  file=sys.stderr, flush=True)

    def report_flight(self, wall: float, final: bool = False) -> None:
        """The flight phase on stderr: every FLIGHT_REPORT_S, when the number of ready vehicles
        changed (at most every FLIGHT_PROGRESS_S), and at its end (``final``)."""
        views = self.fleet.views.values()
        ready = sum(v.phase is Phase.READY for v in views)
        since = wall - self.last_report
        if not (final or since >= FLIGHT_REPORT_S
                or (ready != self.reported_ready and since >= FLIGHT_PROGRESS_S)):
            return
        self.last_report, self.reported_ready = wall, ready
        print(flight_report(ready, len(views), self.fleet.waiting_for()), file=sys.stderr,
              flush=True)

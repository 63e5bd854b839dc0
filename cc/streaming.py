"""The CC's setpoint stream: every vehicle gets a setpoint at ``sil.command_rate_hz``.

What a vehicle is streamed: the position target to its hovering point while in transit (the
flight phase, or flying it again), the acceleration target u of eq. (11) of "QoS-Oriented
Sensing-Communication-Control Co-Design for UAV-Enabled Positioning" (Wang, Liu, Liu, Han)
during the mission, and nothing while it arms and takes off (then, or flown again in the
mission). In lockstep the clock calls :meth:`SetpointStream.stream` once per
sub-slot tick (sim time); in real time a thread of its own does (:meth:`SetpointStream.start`).
Each vehicle's 1 Hz HEARTBEAT (:mod:`cc.heartbeats`, on the CC's clock ``now``: per sim second
in lockstep) rides in the same datagram as its setpoint, or goes alone in that round if it is
streamed none (one message instead of two on the radio: a fleet of hundreds would otherwise
double the radio's messages once a second).
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from scc.mavlink.heartbeat import send_gcs_heartbeat

from .fleet import Fleet
from .heartbeats import HeartbeatSchedule
from .links import FrameBuilder, VehicleLinks, together
from .slot_round import accel_target

STREAM_BUNDLE = 100
"""A round of setpoints goes out in bundles of this many vehicles, the streaming thread giving
way in between: a whole fleet's round held the links for a slot's requests to wait on."""


class SetpointStream:
    """Setpoints to the fleet on ``links``; ``wall`` and ``now`` are the CC's clocks (``now``,
    sim time in lockstep, for the HEARTBEATs and the real-time setpoints' time stamps)."""

    def __init__(self, links: VehicleLinks, fleet: Fleet, command_rate_hz: float,
                 wall: Callable[[], float], now: Callable[[], float], closed: Callable[[], bool]) -> None:
        self.links, self.fleet, self.rate_hz = links, fleet, command_rate_hz
        self.wall, self.now, self.closed = wall, now, closed
        self.targets: np.ndarray | None = None      # u per UAV_A once the mission has started
        self.beats = HeartbeatSchedule()            # each vehicle's HEARTBEAT, on ``now``
        self.threaded = False                       # real time: the setpoint thread runs
        self._stop = threading.Event()
        self._new_targets = threading.Event()

    # ---- HEARTBEATs -------------------------------------------------------------------------
    def heartbeats(self) -> None:
        """Real time, from housekeeping: the HEARTBEATs due that no setpoint round carried (no
        setpoint thread yet, while connecting, or a round 1.5 periods late), each alone."""
        now_ms = self._now_ms()
        late_ms = int(1500 / self.rate_hz) if self.threaded else 0
        with self.links.bundle():
            for j in self.links:
                if self.beats.take(j, now_ms, late_ms):
                    self.links.send(j, send_gcs_heartbeat)

    def _now_ms(self) -> int:
        return int(round(self.now() * 1000))

    # ---- one round ----------------------------------------------------------------------------
    def stream(self, time_ms: int) -> None:
        """One setpoint to every vehicle that needs one."""
        now_ms = self._now_ms()
        views = list(self.fleet.views.items())
        for first in range(0, len(views), STREAM_BUNDLE):
            if first:
                time.sleep(0)               # the main thread may send between two bundles
            with self.links.bundle():
                for j, view in views[first:first + STREAM_BUNDLE]:
                    build = self._setpoint(j, view, time_ms)
                    if self.beats.take(j, now_ms):
                        build = send_gcs_heartbeat if build is None else together(send_gcs_heartbeat, build)
                    if build is not None:
                        self.links.send(j, build)

    def _setpoint(self, j: int, view, time_ms: int) -> FrameBuilder | None:
        """The setpoint vehicle j is streamed now (None: none)."""
        if view.sysid is None:
            return None
        if self.fleet.streams_position(view):
            build = self.fleet.plan.position_target(j, view.sysid, time_ms)
        elif self.targets is not None and self.fleet.streams_accel(view):
            build = accel_target(view.sysid, time_ms, float(self.targets[j - 1, 0]),
                                 float(self.targets[j - 1, 1]))
        else:
            return None
        return build

    # ---- new targets, and the real-time thread ------------------------------------------------
    def set_targets(self, u: np.ndarray | None) -> None:
        self.targets = u

    def targets_ready(self) -> None:
        """Real time: the new targets go out at once."""
        self._new_targets.set()

    def start(self) -> None:
        self.threaded = True
        threading.Thread(target=self._loop, daemon=True, name="setpoints").start()

    def stop(self) -> None:
        self._stop.set()
        self._new_targets.set()                          # wake the streamer to end

    def _loop(self) -> None:
        """Real time: setpoints at command_rate_hz on their own thread (no gap from the loop).
        New targets (:meth:`targets_ready`, when a slot's u is computed) go out at once and
        the period starts again from them: at a low rate (a large fleet's 2 Hz) u would
        otherwise wait up to half a slot and reach the vehicle after the slot it is for."""
        period = 1.0 / self.rate_hz
        nxt = self.wall()
        while not self._stop.is_set():
            try:
                self.stream(time_ms=int(self.now() * 1000))
            except RuntimeError:
                if self.closed():            # the run ended (or failed) under this thread
                    return
                raise
            nxt = max(nxt + period, self.wall() - period)
            if self._new_targets.wait(max(0.0, nxt - self.wall())):
                self._new_targets.clear()
                nxt = self.wall()

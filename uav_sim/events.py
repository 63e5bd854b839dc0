"""A scenario's vehicle events (``scc.events.VEHICLE_KINDS``) as a vehicle process plays them:
when each fires (:class:`Timeline`) and what it does to the vehicle (:class:`VehicleEvents`).

When
    An event fires once, at the first tick the vehicle plays whose time crosses ``at_s`` in the
    event's phase: previous tick's time < at_s <= this tick's time. ``during: mission`` times
    are sim seconds from slot 0 (tick (t, s) of slot t >= 0 is at
    :func:`scc.bus.protocol.tick_time_s`); ``during: takeoff`` times count the flight phase's
    ticks (slot -1, sub n: n * dt / subs). Ticks that arrive one by one and the sub-ticks of a
    lockstep slot's steps are played alike, in real time the slot ticks. A tick that does not
    move its phase's time on (a slot played again) fires nothing; nor does the first tick of a
    restarted process (``--restarted``), whatever came at or before it happened to the process
    that died. The final tick fires nothing.

What
    * ``vehicle_crash``: the process dies at once (exit code 1 after one stderr line naming
      the event), before it plays the tick, with every vehicle it hosts; the supervisor sees a
      crash (``sil.restart``).
    * ``autopilot_reboot``: after the tick, the autopilot goes down
      (:meth:`uav_sim.vehicle.SimVehicle.shut_down`: silent, deaf, motors stopped) until the
      first tick at or after the window's end (:meth:`scc.events.Event.end_s`; a window that
      began in the flight phase ends at the latest at the mission's first tick), where it boots
      afresh (:meth:`~uav_sim.vehicle.SimVehicle.boot`) before the tick is played.
    * ``gcs_mode``: after the tick, a second ground station on the vehicle's link
      (:class:`OtherGcs`: system 255 as MAVProxy, component 230, signed with the link's key)
      sends MAV_CMD_DO_SET_MODE for ``mode`` and the autopilot takes it as any received frame;
      its COMMAND_ACK goes out on the link. An autopilot that is down takes nothing.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Literal, NoReturn

from scc.bus import protocol
from scc.events import VEHICLE_KINDS, Event
from scc.mavlink.commands import send_mode_command
from scc.mavlink.ids import CC_SYSTEM_ID, OTHER_GCS_COMPONENT_ID
from scc.mavlink.node import Node

from .vehicle import SimVehicle

Phase = Literal["takeoff", "mission"]

TIME_EPS_S = 1e-9
"""Tick times are sums of floats ((t + s/subs) dt): one a rounding below at_s is at it."""
CRASH_EXIT_CODE = 1
"""A crash, as the supervisor counts one (a death by a signal or exit code 1)."""


def phase_time(tick: protocol.Tick, slot_s: float, subs: int) -> tuple[Phase, float]:
    """The phase a tick belongs to and its time there: the flight phase counts its ticks from
    0 (slot -1, sub n: n dt / subs), the mission is sim time from slot 0."""
    if tick.slot < 0:
        return "takeoff", tick.sub * slot_s / subs
    return "mission", protocol.tick_time_s(tick, slot_s, subs)


@dataclass(frozen=True)
class Due:
    """An event of the scenario due now: ``events[index]``, or (``boot``) the end of a reboot's
    window (then ``at_s`` is that end)."""

    index: int
    event: Event
    phase: Phase
    at_s: float
    boot: bool = False

    @property
    def where(self) -> str:
        return f"events[{self.index}] {self.event.kind}"


class Timeline:
    """When the vehicle events of UAV_A ``uav`` fire, tick by tick (no clock, no vehicle)."""

    def __init__(self, events: Iterable[Event], uav: int, slot_s: float, subs: int,
                 restarted: bool = False) -> None:
        self.slot_s, self.subs = slot_s, subs
        self.pending = [Due(i, ev, ev.during, ev.at_s) for i, ev in enumerate(events)
                        if ev.kind in VEHICLE_KINDS and ev.body.uav == uav]
        self._last: dict[Phase, float] = {"takeoff": -math.inf, "mission": -math.inf}
        self._fresh = restarted                  # the next tick only sets the phase's time

    def due(self, tick: protocol.Tick) -> list[Due]:
        """What ``tick`` fires (in the order of their times, then of the scenario's list)."""
        if tick.final:
            return []
        phase, now = phase_time(tick, self.slot_s, self.subs)
        prev = self._last[phase]
        if self._fresh:
            self._fresh = False
            self._last[phase] = now
            return []
        if now <= prev:
            return []
        self._last[phase] = now
        due = [d for d in self.pending if self._fires(d, phase, prev, now)]
        for d in due:
            self.pending.remove(d)
        return sorted(due, key=lambda d: (d.at_s, d.index))

    @staticmethod
    def _fires(d: Due, phase: Phase, prev: float, now: float) -> bool:
        at = d.at_s - TIME_EPS_S
        if d.boot:                               # at the window's end, or when its phase is over
            return (d.phase == phase and at <= now) or (d.phase == "takeoff" and phase == "mission")
        return d.phase == phase and prev < at <= now

    def boot_at(self, d: Due, run_end_s: float) -> None:
        """Autopilot reboot ``d`` went down: its boot is due at its window's end."""
        self.pending.append(Due(d.index, d.event, d.phase, d.event.end_s(run_end_s), boot=True))


class OtherGcs:
    """A second ground station on one vehicle's link (as MAVProxy beside the CC would be):
    its own MAVLink node, signed with the link's key and link id as the CC's frames are."""

    def __init__(self, key: bytes | None, link_id: int) -> None:
        self.node = Node(CC_SYSTEM_ID, OTHER_GCS_COMPONENT_ID)
        if key is not None:
            self.node.sign(key, link_id)

    def set_mode(self, vehicle: SimVehicle, mode: str) -> bytes:
        """MAV_CMD_DO_SET_MODE for ``mode`` (a mode of the vehicle's flavour, checked before the
        run) in the flavour's encoding, to the vehicle's autopilot."""
        fl = vehicle.autopilot.flavour
        name = fl.mode_named(mode)
        if name is None:
            raise ValueError(f"{fl.name} flies no mode {mode!r}")
        cmd = fl.command(name)
        send_mode_command(self.node.mav, vehicle.sysid, cmd.base_mode, cmd.main, cmd.sub)
        return self.node.take_bytes()


def crash(where: str) -> NoReturn:
    """Die as a crashed process does: no clean-up, no exit handlers, one line on stderr."""
    print(f"uav_sim: {where}: the vehicle process crashes", file=sys.stderr, flush=True)
    os._exit(CRASH_EXIT_CODE)


class VehicleEvents:
    """Vehicle ``vehicle``'s events: :meth:`before` a tick is played (a crash, a boot),
    :meth:`after` it (a reboot going down, another ground station's command)."""

    def __init__(self, timeline: Timeline, vehicle: SimVehicle, gcs: OtherGcs, run_end_s: float,
                 die: Callable[[str], NoReturn] = crash) -> None:
        self.timeline, self.vehicle, self.gcs = timeline, vehicle, gcs
        self.run_end_s, self.die = run_end_s, die
        self._after: list[Due] = []

    def before(self, tick: protocol.Tick, wall_s: float) -> None:
        """What ``tick`` fires: a crash ends the process here, a boot happens here; the rest
        waits for :meth:`after`."""
        self._after = []
        for d in self.timeline.due(tick):
            if d.boot:
                self.vehicle.boot(wall_s, protocol.tick_time_s(tick, self.timeline.slot_s,
                                                               self.timeline.subs))
            elif d.event.kind == "vehicle_crash":
                self.die(d.where)
            else:
                self._after.append(d)

    def after(self, wall_s: float) -> list[bytes]:
        """Once the tick is played: reboots go down, mode commands are taken; the frames the
        autopilot sends in reply."""
        out: list[bytes] = []
        for d in self._after:
            if d.event.kind == "autopilot_reboot":
                self.vehicle.shut_down()
                self.timeline.boot_at(d, self.run_end_s)
            elif d.event.kind == "gcs_mode":
                out += self.vehicle.handle(self.gcs.set_mode(self.vehicle, d.event.gcs_mode.mode),
                                           wall_s)
        self._after = []
        return out

"""Setpoint intake: which SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT the autopilot can fly
(frames; the type mask as its flavour reads every bit, :meth:`scc.flavours.base.Flavour.target_axes`;
finite values, the acceleration limit) and what they resolve to in its local frame (NED from
home; an axis the mask leaves out is NaN). Whether the current mode takes it is the mode
machine's (:meth:`uav_sim.modes.ModeMachine.accept_setpoint`); what a refused one does, its
flavour's (:attr:`~scc.flavours.base.Flavour.refused_target_stops`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours import Flavour
from scc.flavours.base import TargetAxes, TargetRefusal
from scc.mavlink.ids import Message

from .component import Component
from .guidance import Setpoint
from .modes import ModeMachine

M = mavlink2
NAN = math.nan
#: Refusals an autopilot may answer by stopping (ArduCopter: "input is not valid so stop"); a
#: non-finite or over-limit value is only ignored (the held target stays).
STOPPING_REFUSALS = frozenset({"unsupported_frame", "unsupported_type_mask"})
#: Coordinate frames of SET_POSITION_TARGET_LOCAL_NED; with yaw fixed at 0 the body axes are
#: the NED axes. Offset frames take the position relative to the current one.
FRAMES = {M.MAV_FRAME_LOCAL_NED: False, M.MAV_FRAME_LOCAL_OFFSET_NED: True,
          M.MAV_FRAME_BODY_NED: True, M.MAV_FRAME_BODY_OFFSET_NED: True}
#: Frames of SET_POSITION_TARGET_GLOBAL_INT: True when the altitude is AMSL, False when it is
#: relative to home (terrain-relative is taken as home-relative: the scenario is flat).
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL_INT: True, M.MAV_FRAME_GLOBAL: True,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: False, M.MAV_FRAME_GLOBAL_RELATIVE_ALT: False,
                 M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: False, M.MAV_FRAME_GLOBAL_TERRAIN_ALT: False}


@dataclass(frozen=True)
class LocalTarget:
    """The fields of a SET_POSITION_TARGET_LOCAL_NED that the setpoint handling reads."""

    coordinate_frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    afx: float
    afy: float
    afz: float
    time_boot_ms: int


#: The fields of a local target per group of :class:`TargetAxes` (finite when flown).
_GROUP_FIELDS = (("position_xy", ("x", "y")), ("position_z", ("z",)),
                 ("velocity_xy", ("vx", "vy")), ("velocity_z", ("vz",)),
                 ("acceleration_xy", ("afx", "afy")))


@dataclass(frozen=True)
class MaskReading:
    """A ``type_mask`` as the flavour reads it: the axes flown (or the refusal) and the fields
    of the target those axes fly."""

    axes: TargetAxes | TargetRefusal
    fields: tuple[str, ...]

    @classmethod
    def of(cls, flavour: Flavour, type_mask: int) -> "MaskReading":
        axes = flavour.target_axes(type_mask)
        if isinstance(axes, TargetRefusal):
            return cls(axes, ())
        return cls(axes, tuple(f for group, names in _GROUP_FIELDS if getattr(axes, group)
                               for f in names))


class MaskReadings:
    """The flavour's reading of each type mask seen, computed once per mask
    (:meth:`~scc.flavours.base.Flavour.target_axes` is a function of the mask alone, and a
    setpoint stream repeats one mask; a uint16 mask bounds the table at 65536 entries)."""

    def __init__(self, flavour: Flavour) -> None:
        self.flavour = flavour
        self._seen: dict[int, MaskReading] = {}

    def __call__(self, type_mask: int) -> MaskReading:
        reading = self._seen.get(type_mask)
        if reading is None:
            reading = self._seen[type_mask] = MaskReading.of(self.flavour, type_mask)
        return reading


def target_refusal(msg, reading: MaskReading, accel_limit: float) -> tuple[str, str] | TargetAxes:
    """(counter, STATUSTEXT) for a local target the autopilot cannot fly, else the axes it
    flies (``reading``: its type mask as the flavour reads it)."""
    if msg.coordinate_frame not in FRAMES:
        return "unsupported_frame", f"Setpoint ignored: unsupported coordinate_frame {msg.coordinate_frame}"
    axes = reading.axes
    if isinstance(axes, TargetRefusal):
        return axes.reason, axes.text
    if not all(math.isfinite(getattr(msg, f)) for f in reading.fields):
        return "non_finite", "Setpoint ignored: non-finite value"
    if axes.acceleration_xy:
        norm = math.hypot(msg.afx, msg.afy)
        if norm > accel_limit:
            return "over_limit", f"Setpoint ignored: acceleration {norm:.2f} m/s^2 exceeds {accel_limit:g}"
    return axes


def _pick(xy: bool, z: bool, values: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """The used axes of one group (NaN for one left out), None when none is used."""
    if not (xy or z):
        return None
    return (values[0] if xy else NAN, values[1] if xy else NAN, values[2] if z else NAN)


def resolve_target(msg, axes: TargetAxes, x, altitude: float) -> Setpoint:
    """The target in local NED relative to home; offset frames add the current position
    (``x`` the state, ``altitude`` the height above home)."""
    pos = _pick(axes.position_xy, axes.position_z, (msg.x, msg.y, msg.z))
    if pos is not None and FRAMES[msg.coordinate_frame]:
        pos = (pos[0] + float(x[0]), pos[1] + float(x[1]), pos[2] - altitude)
    vel = _pick(axes.velocity_xy, axes.velocity_z, (msg.vx, msg.vy, msg.vz))
    acc = (msg.afx, msg.afy) if axes.acceleration_xy else None
    return Setpoint(pos, vel, acc, int(msg.time_boot_ms))


class SetpointIntake:
    """SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT in, setpoints to the mode machine."""

    def __init__(self, core: Component, modes: ModeMachine) -> None:
        self.core, self.modes = core, modes
        self.masks = MaskReadings(core.flavour)

    def on_local(self, msg: Message | LocalTarget, now: float, wall: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position, velocity or acceleration targets (yaw ignored)."""
        core = self.core
        axes = target_refusal(msg, self.masks(msg.type_mask), core.params["accel_limit_mps2"])
        if not isinstance(axes, TargetAxes):
            reason, text = axes
            core.count(reason)
            core.text(M.MAV_SEVERITY_WARNING, text, reason, wall)
            if reason in STOPPING_REFUSALS:
                self.modes.refuse_target(now)
            return
        setpoint = resolve_target(msg, axes, core.state.x, core.state.altitude)
        why = self.modes.accept_setpoint(setpoint, now)
        if why is not None:
            core.count("denied_mode")
            core.text(M.MAV_SEVERITY_WARNING, why, "denied_mode", wall)

    def on_global(self, msg: Message, now: float, wall: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT (ArduCopter GUIDED / PX4 OFFBOARD take it too): the
        position (degE7, m) turned into the local frame, then handled as a local target."""
        core = self.core
        amsl = GLOBAL_FRAMES.get(msg.coordinate_frame)
        if amsl is None:
            core.count("unsupported_frame")
            core.text(M.MAV_SEVERITY_WARNING,
                      f"Setpoint ignored: unsupported coordinate_frame {msg.coordinate_frame}",
                      "unsupported_frame", wall)
            self.modes.refuse_target(now)
            return
        north, east = core.telemetry.from_home_e7(msg.lat_int, msg.lon_int)
        height = msg.alt - core.telemetry.ident.origin.alt_m if amsl else msg.alt
        local = LocalTarget(M.MAV_FRAME_LOCAL_NED, msg.type_mask, north, east, -height,
                            msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.time_boot_ms)
        self.on_local(local, now, wall)

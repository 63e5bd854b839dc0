"""Setpoint intake: which SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT the autopilot can fly
(frames, type masks, finite values, the acceleration limit) and what they resolve to in its
local frame (NED from home). Whether the current mode takes it is the mode machine's
(:meth:`uav_sim.modes.ModeMachine.accept_setpoint`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.ids import Message

from .component import Component
from .guidance import Setpoint
from .modes import ModeMachine

M = mavlink2
_POS = M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
_VEL = M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
_ACC = M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
#: (position, velocity, acceleration) used: the combinations ArduCopter's GUIDED accepts.
VALID_TARGETS = frozenset({(True, False, False), (False, True, False), (True, True, False),
                           (False, False, True), (False, True, True), (True, True, True)})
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


def used(type_mask: int) -> tuple[bool, bool, bool]:
    """(position, velocity, acceleration) used: none of the group's ignore bits set."""
    return not type_mask & _POS, not type_mask & _VEL, not type_mask & _ACC


def target_refusal(msg, accel_limit: float) -> tuple[str, str] | None:
    """(counter, STATUSTEXT) for a local target the autopilot cannot fly, None if it can."""
    if msg.coordinate_frame not in FRAMES:
        return "unsupported_frame", f"Setpoint ignored: unsupported coordinate_frame {msg.coordinate_frame}"
    groups = used(msg.type_mask)
    if msg.type_mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET or groups not in VALID_TARGETS:
        return "unsupported_type_mask", f"Setpoint ignored: unsupported type_mask 0x{msg.type_mask:04X}"
    fields = (("x", "y", "z"), ("vx", "vy", "vz"), ("afx", "afy"))
    values = [getattr(msg, f) for u, names in zip(groups, fields) if u for f in names]
    if not all(math.isfinite(v) for v in values):
        return "non_finite", "Setpoint ignored: non-finite value"
    if groups[2]:
        norm = math.hypot(msg.afx, msg.afy)
        if norm > accel_limit:
            return "over_limit", f"Setpoint ignored: acceleration {norm:.2f} m/s^2 exceeds {accel_limit:g}"
    return None


def resolve_target(msg, x, altitude: float) -> Setpoint:
    """The target in local NED relative to home; offset frames add the current position
    (``x`` the state, ``altitude`` the height above home)."""
    use_pos, use_vel, use_acc = used(msg.type_mask)
    pos = vel = acc = None
    if use_pos:
        pos = (msg.x, msg.y, msg.z)
        if FRAMES[msg.coordinate_frame]:
            pos = (pos[0] + float(x[0]), pos[1] + float(x[1]), pos[2] - altitude)
    if use_vel:
        vel = (msg.vx, msg.vy, msg.vz)
    if use_acc:
        acc = (msg.afx, msg.afy)
    return Setpoint(pos, vel, acc, int(msg.time_boot_ms))


class SetpointIntake:
    """SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT in, setpoints to the mode machine."""

    def __init__(self, core: Component, modes: ModeMachine) -> None:
        self.core, self.modes = core, modes

    def on_local(self, msg: Message | LocalTarget, now: float, wall: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position, velocity or acceleration targets (yaw ignored)."""
        core = self.core
        refusal = target_refusal(msg, core.params["accel_limit_mps2"])
        if refusal is not None:
            reason, text = refusal
            core.count(reason)
            core.text(M.MAV_SEVERITY_WARNING, text, reason, wall)
            return
        setpoint = resolve_target(msg, core.state.x, core.state.altitude)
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
            return
        north, east = core.telemetry.from_home_e7(msg.lat_int, msg.lon_int)
        height = msg.alt - core.telemetry.ident.origin.alt_m if amsl else msg.alt
        local = LocalTarget(M.MAV_FRAME_LOCAL_NED, msg.type_mask, north, east, -height,
                            msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.time_boot_ms)
        self.on_local(local, now, wall)

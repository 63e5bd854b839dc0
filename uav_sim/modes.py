"""The autopilot's mode machine: flight mode, arming, take-off, landing and RTL progress, the
setpoint-loss failsafe and setpoint acceptance, each rule as its flavour
(:mod:`scc.flavours`) gives it; and the guidance that follows (:mod:`uav_sim.guidance`).

Guidance log
    Every change of :attr:`ModeMachine.guidance` is appended to
    :attr:`ModeMachine.guidance_log` with the flight-clock time it takes effect (a failsafe takes
    effect when the timeout expired, not when it was noticed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours.base import ModeSpec
from scc.mavlink.heartbeat import send_heartbeat

from .component import Component
from .flight import Guidance
from .guidance import FlightTargets, Setpoint, compute_guidance
from .telemetry import VehicleState

M = mavlink2
TAKEOFF_DONE_M = 0.1                     # take-off complete within this of its height
RTL_ARRIVED_M = 1.0                      # RTL descends once this close to home


@dataclass(frozen=True)
class Refusal:
    """A request the autopilot turns down: the counter, the MAV_RESULT, the STATUSTEXT if any."""

    reason: str
    result: int
    text: str | None = None


class ModeMachine:
    """Mode, armed state, failsafe and targets of one autopilot."""

    def __init__(self, core: Component, boot_now_s: float) -> None:
        self.core, self.flavour = core, core.flavour
        self.targets = FlightTargets(setpoint_s=boot_now_s)
        self.armed = False
        self.mode = self.flavour.boot_mode
        self.in_failsafe = False
        self.guidance = Guidance("idle")
        self.guidance_log: list[tuple[float, Guidance]] = []
        self._quiet_until = -math.inf            # no failsafe can fire before this flight time
        self.update_guidance(boot_now_s)

    # --- state ------------------------------------------------------------------------------
    @property
    def mode_spec(self) -> ModeSpec:
        return self.flavour.modes[self.mode]

    @property
    def in_mission_mode(self) -> bool:
        """Armed in GUIDED / OFFBOARD."""
        return self.armed and self.mode == self.flavour.mission_mode

    def system_status(self) -> int:
        if self.in_failsafe:
            return M.MAV_STATE_CRITICAL
        return M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY

    def send_heartbeat(self) -> None:
        """HEARTBEAT: the flavour's MAV_AUTOPILOT, base_mode and custom_mode."""
        f = self.flavour
        send_heartbeat(self.core.mav, f.base_mode(self.mode, self.armed), f.custom_mode(self.mode),
                       self.system_status(), f.autopilot)

    def stream_alive(self, now: float) -> bool:
        """Setpoints arrived within the failsafe timeout (PX4: the offboard signal is valid)."""
        return now - self.targets.stream_s <= self.core.params["failsafe_timeout_s"]

    # --- the vehicle's progress ---------------------------------------------------------------
    def observe(self, state: VehicleState, now: float) -> None:
        """The vehicle's state after its latest physics step (take-off, landing, RTL progress)."""
        self.core.state, t = state, self.targets
        if t.takeoff is not None and state.altitude >= t.takeoff[2] - TAKEOFF_DONE_M:
            self._takeoff_complete(now)
        behaviour = self.mode_spec.behaviour
        if self.armed and behaviour in ("land", "rtl") and self.core.on_ground \
                and (behaviour == "land" or t.rtl_landing):
            self.set_armed(False, now)           # both autopilots disarm after landing
        if behaviour == "rtl" and not t.rtl_landing \
                and math.hypot(state.x[0], state.x[1]) < RTL_ARRIVED_M:
            t.rtl_landing = True
            self.update_guidance(now)

    def rebase(self, now: float) -> None:
        """The flight clock switched (a clocked vehicle's first tick): restart its timers."""
        self.state_changed()
        self.targets.setpoint_s = now
        if self.targets.stream_s > -math.inf:
            self.targets.stream_s = now

    def _takeoff_complete(self, now: float) -> None:
        """The take-off height is held; PX4's AUTO.TAKEOFF then ends in Hold (its flavour's
        ``mode_after_takeoff``), ArduCopter's GUIDED holds where it got to."""
        t = self.targets
        t.hold_alt, t.takeoff = t.takeoff[2], None
        after = self.flavour.mode_after_takeoff(self.mode)
        if after is not None:
            self.enter_mode(after, now, keep_hold_alt=True)
            self.send_heartbeat()
            return
        self.update_guidance(now)

    # --- requests -------------------------------------------------------------------------------
    def arm(self, forced: bool, now: float) -> Refusal | None:
        if self.armed:
            return None
        why = self.flavour.arming_refusal(self.mode, self.stream_alive(self.targets.setpoint_s))
        if why is not None and not forced:
            return Refusal("arm_refused", self.flavour.mode_refused, why)
        self.set_armed(True, now)
        return None

    def disarm(self, forced: bool, now: float) -> Refusal | None:
        if self.armed and not forced and not self.core.on_ground:
            return Refusal("disarm_refused", self.flavour.mode_refused,
                           self.flavour.disarm_refused_text)
        self.set_armed(False, now)
        return None

    def change_mode(self, name: str, now: float) -> Refusal | None:
        """Enter mode ``name`` if the flavour flies it and allows it now."""
        f = self.flavour
        if name not in f.modes:
            return Refusal("mode_refused", f.mode_refused, f"Flight mode change failed: {name}")
        why = f.mode_change_refusal(name, self.stream_alive(now))
        if why is not None:
            return Refusal("mode_refused", f.mode_refused, why)
        self.enter_mode(name, now)
        return None

    def takeoff(self, param7: float, now: float) -> Refusal | None:
        """MAV_CMD_NAV_TAKEOFF as the flavour takes it (height, preconditions, its mode)."""
        f, x = self.flavour, self.core.state.x
        height = f.takeoff_height(param7, self.core.telemetry.ident.origin.alt_m,
                                  self.core.params["takeoff_alt_m"])
        refused = f.takeoff_refusal(height, self.armed, self.mode, self.core.on_ground)
        if refused is not None:
            return Refusal("takeoff_refused", refused)
        self.targets.takeoff = (float(x[0]), float(x[1]), float(height))
        if f.takeoff_switches_mode:
            return self.change_mode(f.takeoff_mode, now)
        self.update_guidance(now)
        return None

    def accept_setpoint(self, setpoint: Setpoint, now: float) -> str | None:
        """A flyable setpoint: taken (None) or ignored in this mode (the STATUSTEXT why)."""
        f, t = self.flavour, self.targets
        self.state_changed()
        if f.setpoints_are_a_stream:
            t.stream_s = now                     # offboard proof of life, in any mode
        why = f.setpoint_refusal(self.mode)
        if why is not None:
            return why
        t.setpoint, t.setpoint_s = setpoint, now
        t.stopped_in_mission, t.hold_alt = False, None
        in_mission = self.mode == f.mission_mode
        if in_mission:
            t.takeoff = None                     # a target ends a GUIDED take-off (its sub-mode)
        if setpoint.acc is not None and setpoint.pos is None and setpoint.vel is None:
            t.last_accel_slot_ms = setpoint.time_boot_ms
        if in_mission:
            self.update_guidance(now)
        return None

    def refuse_target(self, now: float) -> None:
        """A target it cannot fly arrived: in the mission mode ArduCopter re-initialises GUIDED
        (``mode_guided.init(true)``: the vehicle stops where it is and holds, a take-off ends);
        PX4 keeps flying the held target."""
        if not self.flavour.refused_target_stops or self.mode != self.flavour.mission_mode:
            return
        t = self.targets
        t.setpoint = t.takeoff = t.hold_alt = None
        self.update_guidance(now)

    # --- transitions ------------------------------------------------------------------------------
    def set_armed(self, armed: bool, now: float) -> None:
        t = self.targets
        if armed and not self.armed:
            t.setpoint_s = now
        if not armed:
            t.hold_alt = None
            if self.flavour.disarm_clears_targets:
                t.takeoff, t.setpoint = None, None
        self.armed = armed
        self.update_guidance(now)

    def enter_mode(self, name: str, now: float, keep_hold_alt: bool = False) -> None:
        t = self.targets
        if not keep_hold_alt:
            t.hold_alt = None
        if name != self.mode:
            clear_setpoint, clear_takeoff = self.flavour.clears_on_mode_change(name)
            if clear_setpoint:
                t.setpoint = None
            if clear_takeoff:
                t.takeoff = None
            t.rtl_landing = t.stopped_in_mission = False
            t.setpoint_s = now
        self.mode = name
        self.in_failsafe = False
        self.update_guidance(now)

    # --- failsafe --------------------------------------------------------------------------------
    def state_changed(self) -> None:
        """Something the failsafe depends on changed: check it again at the next call."""
        self._quiet_until = -math.inf

    def check_failsafe_if_due(self, now: float, wall: float) -> None:
        """:meth:`check_failsafe`, unless nothing changed and it cannot fire before ``now``."""
        if now > self._quiet_until:
            self.check_failsafe(now, wall)

    def check_failsafe(self, now: float, wall: float) -> None:
        """Setpoint loss: ArduCopter's guided timeout / PX4's offboard loss (COM_OF_LOSS_T)."""
        if not self.in_mission_mode:
            self._quiet_until = math.inf         # until a mode, arming or setpoint change
            return
        f, t, timeout = self.flavour, self.targets, self.core.params["failsafe_timeout_s"]
        sp = t.setpoint
        since = f.failsafe_since(sp is not None, sp is not None and sp.times_out_in_guided,
                                 t.stopped_in_mission, t.setpoint_s, t.stream_s)
        if since is None:
            self._quiet_until = math.inf
            return
        if now - since <= timeout:
            self._quiet_until = since + timeout
            return
        self._fire_failsafe(f.failsafe_mode(int(self.core.params["failsafe_action"])),
                            since, since + timeout, now, wall)

    def _fire_failsafe(self, target: str, since: float, at: float, now: float, wall: float) -> None:
        """The setpoints were lost at ``at``: say so, then stop in the mission mode or change mode."""
        f, core = self.flavour, self.core
        core.count("failsafe")
        text = f"Failsafe: setpoints lost for {now - since:.1f} s, {target}"
        core.text(M.MAV_SEVERITY_CRITICAL, text, "failsafe", wall)
        if target == f.stop_in_mission_on_failsafe:   # ArduCopter's own: stop, stay GUIDED
            self.targets.stopped_in_mission = True
            self.update_guidance(at)
            return
        if not f.failsafe_keeps_setpoint:
            self.targets.setpoint = None
        self.enter_mode(target, at)
        self.in_failsafe = True
        self.send_heartbeat()                    # a mode change of its own: say so at once

    # --- guidance ------------------------------------------------------------------------------------
    def update_guidance(self, now: float) -> None:
        self.state_changed()
        g = compute_guidance(self.armed, self.mode_spec.behaviour, self.targets, self.core.state,
                             self.core.params)
        if g != self.guidance:
            self.guidance = g
            self.guidance_log.append((now, g))

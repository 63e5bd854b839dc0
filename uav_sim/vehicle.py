"""A simulated UAV_A: true dynamics (eq. 11) with its own process-noise stream and a MAVLink 2
autopilot in front of them. Its ranging payload (eq. 2, 8) is :mod:`uav_sim.payload`."""
from __future__ import annotations

import numpy as np

from scc import streams
from scc.dynamics import step_truth
from scc.sil import mavlink_map as mm
from scc.sil.signing import secure
from scc.world import World

from .autopilot import Autopilot, AutopilotConfig, Command


class SimVehicle:
    """UAV_A `uav` (1-based). `tick(t)` moves it to slot t; `handle()` answers MAVLink."""

    def __init__(self, world: World, uav: int, seed: int) -> None:
        sc = world.scenario
        self.world, self.uav, self.j = world, uav, uav - 1
        self.autopilot = Autopilot(uav, AutopilotConfig(
            accel_limit_mps2=sc.dynamics.accel_limit_mps2,
            failsafe_timeout_s=sc.sil.failsafe_timeout_s,
            failsafe_action=sc.sil.failsafe_action))
        self.sysid = uav
        self.telemetry_mav = mm.make_mav(uav, mm.AUTOPILOT_COMPONENT_ID)
        self.process = streams.process_noise(seed, uav)
        self.x = np.zeros(6)                     # at rest at the HP
        self.slot = -1
        self.applied: list[Command] = []

    def sign_with(self, key: bytes) -> None:
        """MAVLink 2 signing on the autopilot's link (packers and parser)."""
        ap = self.autopilot
        secure(ap._mav, key)
        secure(self.telemetry_mav, key, link_id=1)
        secure(ap._parser.mav, key)

    @property
    def slot_s(self) -> float:
        return self.world.scenario.dynamics.slot_s

    def _input(self, cmd: Command) -> np.ndarray:
        if cmd.kind == "accel":
            return np.array([cmd.ax, cmd.ay])
        if cmd.kind == "brake":                  # decelerate on the velocity
            lim = self.world.scenario.dynamics.accel_limit_mps2
            return np.clip(-self.x[2:4] / self.slot_s, -lim, lim)
        return np.zeros(2)                       # hold: no commanded acceleration

    def tick(self, t: int, now_s: float) -> None:
        """Advance to slot t: x_t = A x_{t-1} + B u_{t-1} + w_{t-1}."""
        if t != self.slot + 1:
            raise ValueError(f"UAV_A {self.uav}: tick {t} after slot {self.slot}")
        if t > 0:
            cmd = self.autopilot.commanded_accel(now_s)
            self.applied.append(cmd)
            out = np.empty(6)
            p = self.world.plant
            step_truth(p.a, p.b, p.q_w_chol, self.x, self._input(cmd), self.process.next(), out)
            self.x = out
        self.slot = t
        self.autopilot.update_telemetry(self.slot_ms(t), (self.x[2], self.x[3]),
                                        self.world.scenario.geometry.altitude_m)

    def slot_ms(self, t: int) -> int:
        return int(round(t * self.slot_s * 1000))

    def telemetry(self) -> list[bytes]:
        """HEARTBEAT and LOCAL_POSITION_NED (velocity)."""
        return [self.autopilot.heartbeat(),
                mm.encode_local_position(self.telemetry_mav, self.slot_ms(self.slot),
                                         (self.x[2], self.x[3]),
                                         self.world.scenario.geometry.altitude_m)]

    def handle(self, data: bytes, now_s: float) -> list[bytes]:
        """MAVLink in -> replies of the autopilot (immediate and queued)."""
        return self.autopilot.handle(data, now_s) + self.autopilot.outgoing()

    def awaits_setpoint(self, t: int) -> bool:
        """Lockstep: is the setpoint of slot t-1 still on its way (armed, offboard, t >= 1)?"""
        ap = self.autopilot
        if t < 1 or not ap.armed or ap.mode != ap.config.offboard_mode or ap.in_failsafe:
            return False
        last = ap.last_setpoint_slot_ms
        return last is None or last < self.slot_ms(t - 1)

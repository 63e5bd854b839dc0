"""A simulated UAV_A: true dynamics (eq. 11) with its own process-noise stream, its sensors
(eq. 2, 8) with their own stream, and a MAVLink 2 autopilot in front of them."""
from __future__ import annotations

import numpy as np

from scc import streams
from scc.dynamics import step_truth
from scc.sil import mavlink_map as mm
from scc.slot import vehicle_sense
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
        self.sense_mav = mm.make_mav(uav, mm.SENSING_COMPONENT_ID)
        self.telemetry_mav = mm.make_mav(uav, mm.AUTOPILOT_COMPONENT_ID)
        self.process = streams.process_noise(seed, uav)
        self.sensor = streams.sensor_noise(seed, uav)
        self.x = np.zeros(6)                     # at rest at the HP
        self.slot = -1
        self.ranges = np.zeros(3)
        self.kin = np.zeros(4)
        self.beacon_ids = [int(b) + 1 for b in world.triples[self.j]]
        self.applied: list[Command] = []
        self.requested: set[int] = set()         # slot_ms of sensing requests not served yet

    @property
    def slot_s(self) -> float:
        return self.world.scenario.dynamics.slot_s

    def _input(self, cmd: Command) -> np.ndarray:
        if cmd.kind == "accel":
            return np.array([cmd.ax, cmd.ay])
        if cmd.kind == "brake":                  # decelerate on the measured velocity
            lim = self.world.scenario.dynamics.accel_limit_mps2
            return np.clip(-self.kin[:2] / self.slot_s, -lim, lim)
        return np.zeros(2)                       # hold: no commanded acceleration

    def tick(self, t: int, now_s: float) -> None:
        """Advance to slot t: x_t = A x_{t-1} + B u_{t-1} + w_{t-1}, then sense slot t."""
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
        s = self.world.scenario.sensing
        vehicle_sense(self.x, self.world.hps[self.j], self.world.beacons_of(self.j),
                      np.sqrt(s.range_variance_m2), s.velocity_std_mps, s.acceleration_std_mps2,
                      self.sensor.next(), self.ranges, self.kin)
        self.autopilot.update_telemetry(self.slot_ms(t), (self.kin[0], self.kin[1]),
                                        self.world.scenario.geometry.altitude_m)

    def slot_ms(self, t: int) -> int:
        return int(round(t * self.slot_s * 1000))

    def telemetry(self) -> list[bytes]:
        """HEARTBEAT and LOCAL_POSITION_NED (measured velocity; x, y unknown onboard)."""
        return [self.autopilot.heartbeat(),
                mm.encode_local_position(self.telemetry_mav, self.slot_ms(self.slot),
                                         (self.kin[0], self.kin[1]),
                                         self.world.scenario.geometry.altitude_m)]

    def handle(self, data: bytes, now_s: float) -> tuple[list[bytes], list[bytes]]:
        """MAVLink in -> (replies on the telemetry link, sensing blobs per beacon link)."""
        replies = self.autopilot.handle(data, now_s) + self.autopilot.outgoing()
        self.requested.update(self.autopilot.pending_sensing())
        return replies, self.serve_requests()

    def serve_requests(self) -> list[bytes]:
        """The sensing report if the current slot was requested (a request that overtook the
        clock waits for its slot; requests for past slots are dropped)."""
        now = self.slot_ms(self.slot)
        blobs = self.sensing_report() if now in self.requested else []
        self.requested = {ms for ms in self.requested if ms > now}
        return blobs

    def awaits_setpoint(self, t: int) -> bool:
        """Lockstep: is the setpoint of slot t-1 still on its way (armed, offboard, t >= 1)?"""
        ap = self.autopilot
        if t < 1 or not ap.armed or ap.mode != ap.config.offboard_mode or ap.in_failsafe:
            return False
        last = ap.last_setpoint_slot_ms
        return last is None or last < self.slot_ms(t - 1)

    def sensing_report(self) -> list[bytes]:
        return mm.encode_sensing_report(
            self.sense_mav, self.slot_ms(self.slot), self.beacon_ids, list(self.ranges),
            (self.kin[0], self.kin[1]), (self.kin[2], self.kin[3]),
            self.world.scenario.geometry.altitude_m)

"""A simulated UAV_A: its truth (the paper's eq. 11 under the autopilot's inner loops) and its
ArduPilot- or PX4-flavoured MAVLink autopilot.

Clocks
    A free-running vehicle (``clocked=False``, the standalone one) flies on the wall clock
    passed to :meth:`SimVehicle.poll` / :meth:`SimVehicle.handle`, in physics steps of
    :data:`uav_sim.flight.SUBSTEP_S`; process noise w_t is added once per slot of wall time
    while it is airborne. A clocked (SIL) vehicle does the same before its first tick, without
    noise; from its first tick on its physics and its autopilot's failsafe timers run only on
    the SIL clock (:meth:`SimVehicle.tick`), and from slot 0 on it follows the paper's hovering
    model, noise included, whatever its height (the batch engine has no ground): one draw of
    ``scc.streams.process_noise(seed, uav)`` per slot, as ``scc/engine.py`` draws it. In
    lockstep its 1 Hz HEARTBEAT also runs on that clock (:meth:`SimVehicle.sim_heartbeat`).

Bit-exactness
    A slot that ran on one held acceleration target u moves the truth with
    ``step_truth(plant.a, plant.b, plant.q_w_chol, x, u, z, out)``, the batch engine's call.
    Any other slot is integrated piecewise (each guidance law for the time it was in force)
    by :class:`uav_sim.flight.FlightModel`, then the slot's noise is added.
"""
from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc import streams
from scc.flavours import Flavour
from scc.flavours import flavour as flavour_named
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import CC_SYSTEM_ID
from scc.world import World

from .autopilot import Autopilot, AutopilotSetup
from .flight import SUBSTEP_S, FlightModel, Guidance
from .guidance import motors_off
from .telemetry import HEARTBEAT_S, VehicleState

M = mavlink2
SIM_BEAT_TOLERANCE_S = 1e-9
"""Sim times a HEARTBEAT_S apart may differ by rounding (slot ticks at prelude + t Δt)."""


def default_sysid(uav: int) -> int:
    """MAVLink system id of UAV_A ``uav``: itself up to 254, then wrapping into 1..254."""
    return uav if uav <= 254 else ((uav - 1) % 254) + 1


def stream_phase(uav: int) -> float:
    """UAV_A ``uav``'s phase of its periodic messages: the golden-ratio sequence, so that the
    vehicles of a fleet of any size spread their sends evenly over an interval."""
    return (uav * 0.6180339887498949) % 1.0


def default_params(world: World, sysid: int, flavour: Flavour, clocked: bool) -> dict[str, float]:
    """The autopilot's parameter values (SI units) from the scenario and the flavour's defaults
    (``sil.failsafe_action`` through the flavour's ``failsafe_action_of``: SCC_FS_ACT 1 BRAKE,
    2 LOITER; COM_OBL_RC_ACT 5 Hold, 0 Position).

    A standalone vehicle takes commands from any ground station (MAVSDK is system 245,
    QGroundControl and MAVProxy 255); a SIL vehicle only from the control centre (system
    255, SYSID_ENFORCE = 1), so that nothing else on its radio link can steer it.
    """
    sc = world.scenario
    return {
        "sysid": sysid, "gcs_sysid": CC_SYSTEM_ID, "gcs_enforce": 1 if clocked else 0,
        "failsafe_timeout_s": sc.sil.failsafe_timeout_s,
        "failsafe_action": flavour.failsafe_action_of[sc.sil.failsafe_action],
        "accel_limit_mps2": sc.dynamics.accel_limit_mps2,
        **flavour.vehicle_defaults,
        "arming_check": 1, "sr_ext_stat_hz": 1, "sr_position_hz": 1, "sr_extra1_hz": 0, "sr_extra3_hz": 0,
    }


class SimVehicle:
    """UAV_A ``uav`` (1-based): truth, inner loops and autopilot.

    Attributes:
        x: the truth in the paper's state order, relative to the hovering point.
        altitude_m: truth height above home (the HP), 0 on the ground.
        slot: last slot the truth moved to (-1 before the first tick).
        autopilot: the MAVLink autopilot (``.node``; a new one after each reboot).
    """

    def __init__(self, world: World, uav: int, seed: int, *, sysid: int | None = None,
                 flavour: str | None = None, clocked: bool = True,
                 boot_wall_s: float | None = None) -> None:
        sc = world.scenario
        self.world, self.uav, self.j = world, uav, uav - 1
        self.sysid = default_sysid(uav) if sysid is None else sysid
        self.clocked = clocked
        fl = flavour_named(sc.sil.autopilot if flavour is None else flavour)
        wall = time.monotonic() if boot_wall_s is None else boot_wall_s
        hp = world.hps[self.j]
        setup = AutopilotSetup(fl, self.sysid, Origin.of(sc), (float(hp[0]), float(hp[1])),
                               default_params(world, self.sysid, fl, clocked),
                               stream_phase=stream_phase(uav))
        self.autopilot = Autopilot(setup, boot_wall_s=wall, boot_now_s=wall)
        self.flight = FlightModel(sc.dynamics.lag_time_constant_s,
                                  self.autopilot.params["accel_limit_mps2"])
        self.flight.prepare()                    # nothing slow on the first airborne step
        self.process = streams.process_noise(seed, uav)
        self.slot = -1
        self._slot_s = sc.dynamics.slot_s
        self._ticked = False                     # a tick of slot >= 0 came: the paper's slots
        self._prelude = False                    # ticks of slot < 0 came: flight phase on sim time
        self._sim_s = 0.0
        self._wall = wall
        self._phys_s = wall                      # flight-clock time the physics reached
        self._noise_next = wall + self._slot_s   # free run: next slot boundary for noise
        self._guidance = self.autopilot.guidance
        self._down = False                       # the autopilot is down (a reboot's window)
        self._next_sim_beat = -math.inf          # lockstep: the next HEARTBEAT on sim time
        self._log: list[tuple[float, Guidance]] = []   # changes not in the autopilot's log
        self._earlier_counters: dict[str, int] = {}    # of the autopilot before its reboots
        self.autopilot.take_guidance_log()
        self._observe(wall)

    def sign_with(self, key: bytes) -> None:
        """MAVLink 2 signing on the autopilot's link: what it sends is signed, only validly
        signed frames are accepted (one pymavlink object for both)."""
        self.autopilot.node.sign(key)

    # --- the autopilot's power (a scenario's autopilot_reboot: uav_sim.events) -----------------
    @property
    def autopilot_down(self) -> bool:
        return self._down

    @property
    def counters(self) -> dict[str, int]:
        """Everything the autopilot rejected or dropped, by reason, over all its boots."""
        now, before = self.autopilot.counters, self._earlier_counters
        return {k: now.get(k, 0) + before.get(k, 0) for k in (*now, *(k for k in before if k not in now))}

    def shut_down(self) -> None:
        """The autopilot stops, from the flight clock's now: it sends nothing, takes no frame
        and runs no timer. Its motors stop with it: the airframe falls as a vehicle disarmed
        in the air does (:func:`uav_sim.guidance.motors_off`) and lies on the ground once down."""
        if self._down:
            return
        now = self._catch_up(self._wall)
        self._log += self.autopilot.take_guidance_log()
        self._log.append((now, motors_off(self.altitude_m)))
        self._down = True

    def boot(self, wall_s: float, sim_s: float | None = None) -> None:
        """The autopilot boots afresh where the airframe is (:meth:`Autopilot.rebooted`):
        disarmed, in its flavour's boot mode, with a new boot time; in the air it goes on
        falling until something arms it. ``sim_s``: the SIL tick it boots at, about to be
        played (its flight clock starts there)."""
        if not self._down:
            return
        self._wall = max(self._wall, wall_s)
        now = self._catch_up(self._wall)
        if sim_s is not None and (self._ticked or self._prelude):
            now = max(now, sim_s)
        self._earlier_counters = self.counters
        self.autopilot = self.autopilot.rebooted(boot_wall_s=self._wall, boot_now_s=now)
        self._down = False
        self.autopilot.start(self._state(), now)
        self.autopilot.take_guidance_log()
        self._log.append((now, self.autopilot.guidance))
        self._sync_params()

    # --- truth -------------------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        return self.flight.x

    @property
    def altitude_m(self) -> float:
        return self.flight.altitude

    def slot_ms(self, t: int) -> int:
        return int(round(t * self._slot_s * 1000))

    @property
    def sim_ms(self) -> int | None:
        """The SIL clock's time this vehicle has played, in ms; None before its first slot tick
        (free run or the flight phase)."""
        return int(round(self._sim_s * 1000)) if self._ticked else None

    # --- MAVLink ------------------------------------------------------------------------------
    def handle(self, data: bytes, wall_s: float) -> list[bytes]:
        """MAVLink bytes from the CC/GCS link -> immediate replies of the autopilot."""
        now = self._catch_up(wall_s)
        if self._down:
            return []                            # nobody takes it
        replies = self.autopilot.handle(data, now, wall_s)
        self._sync_params()
        return replies

    def poll(self, wall_s: float) -> list[bytes]:
        """Frames due now (HEARTBEAT, streams, queued notices); free-run physics."""
        now = self._catch_up(wall_s)
        return [] if self._down else self.autopilot.poll(now, wall_s)

    def tick(self, t: int, sim_s: float) -> list[bytes]:
        """SIL clock: sim time ``sim_s`` in slot ``t``; a new ``t`` moves the truth to slot t.

        Ticks of a slot t < 0 (the CC's flight phase before slot 0 in lockstep) run the
        free-flight physics on the SIL clock instead of the wall clock, without noise.
        """
        if not self.clocked:
            raise RuntimeError(f"UAV_A {self.uav}: tick() on a free-running vehicle")
        if t < 0:
            if not self._ticked:
                self._prelude_tick(sim_s)
            return [] if self._down else self.autopilot.poll(self._sim_s, self._wall)
        if not self._ticked:
            self._first_tick(t, sim_s)
        elif t > self.slot:
            self._sim_s = max(self._sim_s, sim_s)
            for s in range(self.slot + 1, t + 1):
                self._move_to_slot(s)
        else:
            self._sim_s = max(self._sim_s, sim_s)
        return [] if self._down else self.autopilot.poll(self._sim_s, self._wall)

    def sim_heartbeat(self, sim_s: float) -> list[bytes]:
        """Lockstep, at a sub-slot tick at sim time ``sim_s``: the autopilot's 1 Hz HEARTBEAT on
        its own clock, which in lockstep is the SIL's (a lockstepped SITL's scheduler runs on
        sim time too), with the first sub-slot tick at least HEARTBEAT_S after the last one
        (tick (t, 1) of every slot when Δt = 1 s), so the CC's watch sees each slot's mode and
        state without asking; it rides the vehicle's one answer to the slot's steps. Its
        wall-clock HEARTBEAT goes on as well. Nothing while the autopilot is down."""
        if self._down or sim_s < self._next_sim_beat - SIM_BEAT_TOLERANCE_S:
            return []
        self._next_sim_beat = sim_s + HEARTBEAT_S
        self.autopilot.send_heartbeat()
        return self.autopilot.node.take()          # the tick's poll has just run

    def awaits_setpoint(self, t: int, sub: int = 0) -> bool:
        """Lockstep: armed in GUIDED/OFFBOARD and the acceleration target the CC sent before
        tick (t, sub) not in: slot t-1's before the slot's first tick, slot t's before the
        sub-slot ticks (the CC sends u_t as it closes slot t, then ticks (t, 1), (t, 2) ...).
        A target that came in after a sub-slot tick would take effect from that tick's time,
        not from the slot's start, and the truth would leave the batch engine's."""
        ap = self.autopilot
        need = t - 1 if sub == 0 else t
        if need < 0 or self._down or not ap.in_mission_mode or ap.in_failsafe:
            return False
        last = ap.last_accel_slot_ms
        return last is None or last < self.slot_ms(need)

    # --- clocks ----------------------------------------------------------------------------------
    def _catch_up(self, wall_s: float) -> float:
        """Advance the free-run physics to the flight clock (the wall clock before any tick,
        the SIL clock in the flight phase); return the autopilot's flight clock."""
        self._wall = max(self._wall, wall_s)
        if self._ticked:
            return self._sim_s
        target = self._sim_s if self._prelude else self._wall
        steps = int((target - self._phys_s) / SUBSTEP_S + 1e-6)
        if steps > 0:
            self._free_run(steps)
        return target

    def _prelude_tick(self, sim_s: float) -> None:
        """A flight-phase tick: the first switches the flight clock to the SIL's."""
        if not self._prelude:
            self._catch_up(self._wall)
            self._apply_log(self._take_log())
            self._prelude = True
            self._sim_s = self._phys_s = sim_s
            self._rebase(sim_s)
            return
        self._sim_s = max(self._sim_s, sim_s)
        self._catch_up(self._wall)

    def _free_run(self, steps: int) -> None:
        """``steps`` physics steps of SUBSTEP_S on the guidance in force (changes take effect
        at the next step), noise at each wall-clock slot boundary while airborne."""
        self._apply_log(self._take_log())
        idle = self._guidance.law == "idle" and self.flight.on_ground
        end = self._phys_s + steps * SUBSTEP_S
        if not idle:
            self.flight.advance(steps * SUBSTEP_S, self._guidance)
        self._phys_s = end
        while self._noise_next <= end:
            if not self.clocked and not self.flight.on_ground:
                self.flight.add_noise(self.world.plant.q_w_chol, self.process.next())
            self._noise_next += self._slot_s
        self._observe(end)

    def _apply_log(self, log: list[tuple[float, Guidance]]) -> None:
        if log:
            self._guidance = log[-1][1]

    def _first_tick(self, t: int, sim_s: float) -> None:
        """Switch to the SIL slots: noise draws of slots before ``t`` skipped, timers rebased
        (the slot clock may restart below the flight phase's)."""
        self._catch_up(self._wall)
        self._apply_log(self._take_log())
        self._ticked = True
        self._sim_s = sim_s
        self._rebase(sim_s)
        if t > 0:
            self.process.take(t)
        self.slot = t

    def _move_to_slot(self, s: int) -> None:
        """Truth from slot s-1 to slot s: piecewise guidance, then the slot's noise."""
        start, end = (s - 1) * self._slot_s, s * self._slot_s
        if not self._down:
            self.autopilot.check_failsafe(end, self._wall)
        segments = self._segments(start, end, self._take_log())
        z = self.process.next()
        p = self.world.plant
        g = segments[0][1]
        if len(segments) == 1 and g.law == "accel":
            self.flight.step_slot(p.a, p.b, p.q_w_chol, np.asarray(g.xy, dtype=float), z)
            self.flight.advance_vertical(end - start, g)
        else:
            for duration, seg in segments:
                self.flight.advance(duration, seg, horizontal_on_ground=True)
            self.flight.add_noise(p.q_w_chol, z)
        self.slot = s
        self._observe(end)

    def _segments(self, start: float, end: float,
                  log: list[tuple[float, Guidance]]) -> list[tuple[float, Guidance]]:
        """[(duration, guidance)] covering [start, end]; equal neighbours merged."""
        out: list[tuple[float, Guidance]] = []
        t, g = start, self._guidance
        for at, new in log:
            at = min(max(at, start), end)
            if new == g:
                continue
            if at > t:
                out.append((at - t, g))
            t, g = at, new
        if end > t or not out:
            out.append((end - t, g))
        self._guidance = g
        merged: list[tuple[float, Guidance]] = []
        for duration, seg in out:
            if merged and merged[-1][1] == seg:
                merged[-1] = (merged[-1][0] + duration, seg)
            else:
                merged.append((duration, seg))
        return merged

    # --- glue ------------------------------------------------------------------------------------
    def _landed_state(self) -> int:
        f, g = self.flight, self._guidance
        if f.on_ground:
            return M.MAV_LANDED_STATE_ON_GROUND
        if self.autopilot.taking_off and f.climb_rate > 0:
            return M.MAV_LANDED_STATE_TAKEOFF
        if g.climb is not None and g.climb < 0 and g.up_mps == 0.0 and f.climb_rate < 0:
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def _state(self) -> VehicleState:
        f = self.flight
        return VehicleState(f.x.copy(), f.altitude, f.climb_rate, self._landed_state())

    def _observe(self, now: float) -> None:
        if not self._down:
            self.autopilot.observe(self._state(), now)

    def _rebase(self, now: float) -> None:
        if not self._down:                       # a booting autopilot starts on the new clock
            self.autopilot.rebase(now)

    def _take_log(self) -> list[tuple[float, Guidance]]:
        """Guidance changes since the last call: the vehicle's own (an autopilot going down or
        booting), then the autopilot's."""
        log, self._log = self._log, []
        if not self._down:
            log += self.autopilot.take_guidance_log()
        return log

    def _sync_params(self) -> None:
        """Parameters the flight model reads (a PARAM_SET may have changed them)."""
        params = self.autopilot.params
        self.flight.accel_limit = params["accel_limit_mps2"]
        self.flight.speed_limit = params["speed_limit_mps"]

"""Flight model of a simulated UAV_A: the paper's horizontal dynamics under the autopilot's
inner loops, and a kinematic vertical axis.

Horizontal axes
    The truth is the paper's state x = [dq_x, dq_y, v_x, v_y, a_x, a_y] (eq. 1) relative to the
    hovering point, driven by the commanded acceleration u through eq. (56)-(58): a triple
    integrator per axis with a first-order acceleration lag rho. A whole slot on one held
    acceleration target is one step of :func:`scc.models.dynamics.step_truth` with the batch engine's
    A, B and Q_w (bit-exact with ``scc sim``). Every other guidance law (velocity, position,
    stop-and-hold, drift) is integrated in sub-steps h <= :data:`SUBSTEP_S` of the same model
    (``scc.models.dynamics.zoh_discretisation(rho, h)``, the ZOH in closed form, and ``step_truth``
    with zero noise; no python-control in a vehicle, nothing slow in its loop), the inner loop
    computing u from the state at the start of each sub-step, clipped to the acceleration limit.
    The inner loops are ArduPilot/PX4-style cascades: position error -> velocity command (P,
    speed-limited) -> acceleration command (P on the velocity error). With K_P = 0.5 /s and
    K_V = 2 /s the continuous closed loop is s^2 + K_V s + K_V K_P = (s + 1)^2: critically damped.

Vertical axis
    Kinematic, outside the paper's model: the height follows its target at a limited climb or
    descent speed (first order, gain :data:`K_Z`). The vehicle is on the ground at height 0.

Process noise is not added here: the vehicle adds L_w z once per slot (:meth:`add_noise`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from scc.models.dynamics import step_truth, zoh_discretisation

HorizontalLaw = Literal["idle", "accel", "velocity", "position", "stop", "drift"]

#: Longest physics sub-step of the inner loops (s).
SUBSTEP_S = 0.02
#: Position loop gain (1/s): velocity command per metre of position error.
K_P = 0.5
#: Velocity loop gain (1/s): acceleration command per m/s of velocity error.
K_V = 2.0
#: Height loop gain (1/s).
K_Z = 1.0
#: Speed below which a stopping vehicle latches its hold position (m/s).
STOPPED_MPS = 0.05
_NO_NOISE = np.zeros((6, 6))
_ZERO6 = np.zeros(6)


@dataclass(frozen=True)
class Guidance:
    """What the autopilot asks the vehicle to fly (one control law, held until the next).

    ``law``: ``idle`` (on the ground, motors off: nothing moves), ``accel`` (u = ``xy``),
    ``velocity`` (velocity target ``xy``, m/s), ``position`` (position target ``xy``, m from
    home, with velocity feed-forward ``ff``), ``stop`` (decelerate, then hold where stopped),
    ``drift`` (zero commanded acceleration: level attitude, no position hold).
    Vertical: ``alt`` is the target height above home (m, up; None holds the current height);
    ``climb`` a vertical speed target (m/s, up) used when ``alt`` is None; ``up_mps`` /
    ``down_mps`` the climb and descent speed limits.
    """

    law: HorizontalLaw = "idle"
    xy: tuple[float, float] = (0.0, 0.0)
    ff: tuple[float, float] = (0.0, 0.0)
    alt: float | None = None
    climb: float | None = None
    up_mps: float = 2.5
    down_mps: float = 1.5


@dataclass
class FlightModel:
    """Truth of one vehicle and its inner loops.

    Args:
        rho: acceleration lag time constant (s).
        accel_limit: |u| limit of the inner loops (m/s^2), per axis.
        speed_limit: horizontal speed limit of position targets (m/s).
    """

    rho: float
    accel_limit: float
    speed_limit: float = 10.0
    x: np.ndarray = field(default_factory=lambda: np.zeros(6))
    altitude: float = 0.0
    climb_rate: float = 0.0
    _hold: tuple[float, float] | None = None
    _flying: Guidance | None = None
    _zoh: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    _out: np.ndarray = field(default_factory=lambda: np.zeros(6))
    _u: np.ndarray = field(default_factory=lambda: np.zeros(2))

    # --- state ----------------------------------------------------------------------------
    @property
    def on_ground(self) -> bool:
        """True at height 0 and not climbing."""
        return self.altitude <= 0.0 and self.climb_rate <= 0.0

    def _start(self, g: Guidance) -> None:
        """A new law forgets the hold position the previous one latched."""
        if g != self._flying:
            self._flying, self._hold = g, None

    # --- integration ------------------------------------------------------------------------
    def prepare(self) -> None:
        """Make flying cost no more than flying: the sub-step's A, B computed and the compiled
        step loaded (numba), before the vehicle answers its first frame."""
        a, b = self.discretisation(SUBSTEP_S)
        step_truth(a, b, _NO_NOISE, np.zeros(6), np.zeros(2), _ZERO6, np.zeros(6))

    def discretisation(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """A_h, B_h of eq. (11) for a step h (exact ZOH in closed form, cached per step length)."""
        key = round(h, 12)
        ab = self._zoh.get(key)
        if ab is None:
            if len(self._zoh) > 64:
                self._zoh.clear()
            ab = self._zoh[key] = zoh_discretisation(self.rho, key)
        return ab

    def step_slot(self, a: np.ndarray, b: np.ndarray, l_w: np.ndarray, u: np.ndarray,
                  z: np.ndarray) -> None:
        """One whole slot on one held acceleration u, with noise z: exactly the batch step."""
        self._flying = None
        step_truth(a, b, l_w, self.x, u, z, self._out)
        self.x[:] = self._out

    def add_noise(self, l_w: np.ndarray, z: np.ndarray) -> None:
        """x += L_w z (the slot's process noise w_t of eq. 11)."""
        self.x += l_w @ z

    def advance(self, duration: float, g: Guidance, *, horizontal_on_ground: bool = False) -> None:
        """Fly ``g`` for ``duration`` seconds (no noise), in sub-steps of at most SUBSTEP_S.

        On the ground the horizontal state is frozen unless ``horizontal_on_ground`` (the
        clocked SIL vehicle follows the paper's hovering model from slot 0 on, see vehicle.py).
        """
        if duration <= 0.0:
            return
        self._start(g)
        n = max(1, math.ceil(duration / SUBSTEP_S - 1e-9))
        h = duration / n
        a, b = self.discretisation(h)
        for _ in range(n):
            self._vertical(g, h)
            if g.law == "idle" and not horizontal_on_ground:
                continue
            if self.on_ground and not horizontal_on_ground:
                self.x[2:] = 0.0
                continue
            self._command(g)
            step_truth(a, b, _NO_NOISE, self.x, self._u, _ZERO6, self._out)
            self.x[:] = self._out

    def advance_vertical(self, duration: float, g: Guidance) -> None:
        """Only the vertical axis (the horizontal one moved by an exact slot step)."""
        if g.alt is None and g.climb is None:
            self.climb_rate = 0.0                # holding the height: nothing to integrate
            return
        n = max(1, math.ceil(duration / SUBSTEP_S - 1e-9))
        for _ in range(n):
            self._vertical(g, duration / n)

    # --- inner loops ----------------------------------------------------------------------------
    def _clip(self, ax: float, ay: float) -> None:
        lim = self.accel_limit
        self._u[0] = min(max(ax, -lim), lim)
        self._u[1] = min(max(ay, -lim), lim)

    def _velocity_loop(self, vx: float, vy: float) -> None:
        self._clip(K_V * (vx - self.x[2]), K_V * (vy - self.x[3]))

    def _position_loop(self, px: float, py: float, ffx: float, ffy: float) -> None:
        vx, vy = ffx + K_P * (px - self.x[0]), ffy + K_P * (py - self.x[1])
        speed = math.hypot(vx, vy)
        if speed > self.speed_limit:
            vx, vy = vx * self.speed_limit / speed, vy * self.speed_limit / speed
        self._velocity_loop(vx, vy)

    def _command(self, g: Guidance) -> None:
        """u for the current sub-step."""
        if g.law == "accel":
            self._clip(*g.xy)
        elif g.law == "velocity":
            self._velocity_loop(*g.xy)
        elif g.law == "position":
            self._position_loop(*g.xy, *g.ff)
        elif g.law == "stop":
            if self._hold is None and math.hypot(self.x[2], self.x[3]) < STOPPED_MPS:
                self._hold = (float(self.x[0]), float(self.x[1]))
            if self._hold is None:
                self._velocity_loop(0.0, 0.0)
            else:
                self._position_loop(*self._hold, 0.0, 0.0)
        else:                                    # drift, or idle in the paper's model
            self._u[:] = 0.0

    def _vertical(self, g: Guidance, h: float) -> None:
        if g.law == "idle" and self.altitude <= 0.0:
            self.climb_rate = 0.0
            return
        if g.alt is not None:
            rate = K_Z * (g.alt - self.altitude)
        elif g.climb is not None:
            rate = g.climb
        else:
            rate = 0.0
        rate = min(max(rate, -g.down_mps), g.up_mps)
        self.altitude = max(self.altitude + rate * h, 0.0)
        self.climb_rate = rate if self.altitude > 0.0 else max(rate, 0.0)

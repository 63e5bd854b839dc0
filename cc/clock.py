"""The CC's SIL clock: one interface, two drivers (lockstep and real time).

The CC runs the slotted loop of Fig. 2 of "QoS-Oriented Sensing-Communication-Control Co-Design
for UAV-Enabled Positioning" (Wang, Liu, Liu, Han) either

* in **lockstep** (:class:`LockstepClock`): sim time advances only when the CC publishes a
  tick; every process (radio, vehicles, evaluator) moves one tick at a time, so the run equals
  the batch engine bit for bit; or
* in **real time** (:class:`RealtimeClock`): sim time is the wall clock since the CC started;
  a slot starts on its deadline, the reports are taken until the report deadline, and a slot
  whose u is ready after the slot's end is a named deadline miss.

This module is the only place in ``cc/`` that reads the wall clock (through an injectable
:class:`TimeSource`), except the telemetry log (:mod:`cc.tlog`): its timestamps are wall
time (microseconds since the epoch, as the tlog format has them) and its flush timer too.
The CC's mission is written once against :class:`SilClock`; what differs between the modes is
in the two drivers, which drive the CC through the few steps of :class:`Paced`.

Sim time, as every node computes it: tick (slot t, sub-tick s) is
:func:`slot_time_s` = ``(t + s / subs) * dt`` into the mission
(:func:`scc.bus.protocol.tick_time_s`, which the vehicles use), ``subs`` = ticks per slot
(:func:`scc.bus.protocol.subticks`). The CC's mission clock adds the flight phase before it
(``prelude_s``, sim time in lockstep).

Lockstep messages per slot (what the lockstep rate is made of): tick (t, 0), whose channel
state the radio has already sent after the previous slot's end; the allocation and the sensing
requests, waiting for the radio's end of the slot (the one round trip a slot waits for); then
one :class:`~scc.bus.lockstep.SlotSteps` with u, the HEARTBEAT polls of external autopilots
(the project's vehicles send theirs on sim time unasked) and the ``subs - 1``
sub-ticks (t, 1..subs-1) each with its round of setpoints, which the radio hands each vehicle
as one message (with a bridged endpoint: a tick and a setpoint round per sub-tick instead).
Every slot ends with its records written and the checkpoint replaced
(:meth:`cc.recorder.Recorder.commit`; fsynced once a second of wall time).
"""
from __future__ import annotations

import math
import queue
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, ContextManager, Protocol

import numpy as np

from scc.bus import protocol
from scc.bus import lockstep
from scc.node import ProcessError, timed_out
from scc.bus.session import Bus

from .counters import SilCounters

HOUSEKEEPING_PERIOD_S = 0.05
"""The longest the CC waits for a message before doing its housekeeping again."""
THIN_SETTLE_S = 3.0
"""Real time: the CC handles the answers to its telemetry requests this long before slot 0."""
SLOT_RETRY_S = 3.0
"""Lockstep: the radio part of a slot is played again after this long without its end."""


def slot_time_s(slot: int, sub: int, subs: int, slot_s: float) -> float:
    """Sim time of tick (slot, sub) into the mission: ``(slot + sub / subs) * slot_s``."""
    return protocol.tick_time_s(protocol.Tick(slot, sub), slot_s, subs)


def slot_ms(slot: int, sub: int, subs: int, slot_s: float) -> int:
    """:func:`slot_time_s` in whole milliseconds (the time stamps of the CC's frames)."""
    return int(round(slot_time_s(slot, sub, subs, slot_s) * 1000))


def prelude_time_s(ticks: int, subs: int, slot_s: float) -> float:
    """Lockstep flight phase: the CC's clock after ``ticks`` ticks of ``slot_s / subs`` from 0
    (the vehicles count the same ticks as slot -1, sub 0, 1, ...)."""
    return ticks * slot_s / subs


@dataclass(frozen=True)
class TimeSource:
    """Where the wall clock is read (a test injects a fake)."""

    monotonic: Callable[[], float] = time.monotonic
    perf_counter: Callable[[], float] = time.perf_counter


class Paced(Protocol):
    """What a clock driver asks of the CC (:class:`cc.service.ControlCentre`)."""

    def handle(self, timeout: float) -> None:
        """Housekeeping, then handle one received sample (waiting at most ``timeout``)."""

    def all_ready(self) -> bool: ...
    def waiting_for(self) -> str: ...
    def step_fleet(self) -> None: ...
    def refresh_views(self) -> None: ...
    def stream(self, time_ms: int) -> None: ...
    def start_streamer(self) -> None: ...
    def poll_heartbeats(self) -> None: ...
    def targets_ready(self) -> None: ...
    def slot_done(self, t: int) -> bool: ...
    def replay_slot(self, t: int) -> None: ...
    def close_reports(self) -> None: ...
    def collect(self) -> ContextManager[list]:
        """The datagrams sent in the block, handed back instead of published."""


class SilClock(ABC):
    """The CC's clock and pacing; :class:`LockstepClock` or :class:`RealtimeClock`."""

    mode: ClassVar[str]
    realtime: ClassVar[bool]
    fleet_on_wall_clock: ClassVar[bool]
    """Does housekeeping step the fleet before the mission too (on the wall clock)?"""
    streams_positions: ClassVar[bool]
    """Does the flight phase ask for a position stream (else it polls, tick by tick)?"""

    def __init__(self, slot_s: float, subs: int, bus: Bus, clock_key: str, tally: SilCounters,
                 source: TimeSource = TimeSource()) -> None:
        self.slot_s, self.subs = slot_s, subs
        self.bus, self.clock_key, self.tally, self.source = bus, clock_key, tally, source
        self.node: Paced | None = None
        self.start_wall = source.monotonic()
        self.prelude_s = 0.0          # lockstep: sim time of the flight phase
        self.flight_s = 0.0           # how long the flight phase took (sim or wall)
        self.start_slot = 0
        self.loop_s = 0.0             # wall time of the slot loop (metrics.json sil.slot_loop_s)
        self._loop_t0 = self.start_wall

    def attach(self, node: Paced) -> None:
        self.node = node

    # ---- reading the clocks --------------------------------------------------------------
    def wall(self) -> float:
        """Wall-clock seconds (monotonic): time-outs, housekeeping, the fleet's wall watch."""
        return self.source.monotonic()

    def perf(self) -> float:
        """A high-resolution stopwatch reading (the CC's compute time per slot)."""
        return self.source.perf_counter()

    @abstractmethod
    def now(self) -> float:
        """The CC's clock: sim time in lockstep (the flight phase's included), wall time since
        start in real time."""

    @abstractmethod
    def mission_zero(self) -> float:
        """Where slot 0 starts on :meth:`now` (known once the mission started): ``now() -
        mission_zero()`` is sim seconds from slot 0, the time base of a scenario's events."""

    def slot_ms(self, t: int, sub: int = 0) -> int:
        return slot_ms(t, sub, self.subs, self.slot_s)

    # ---- publishing and waiting ----------------------------------------------------------
    def tick(self, slot: int, sub: int = 0, final: bool = False, resend: bool = False) -> None:
        """Publish a clock tick (through the link emulator, after every command sent before);
        ``resend``: see :class:`~scc.bus.protocol.Tick`."""
        self.bus.put(self.clock_key, protocol.Tick(slot, sub, final, resend).encode())

    def pump(self, timeout: float, what: str, until: Callable[[], bool]) -> None:
        """Handle messages (and housekeeping) until ``until()`` holds; after ``timeout`` s of
        wall time a ProcessError naming ``what``."""
        deadline = self.wall() + timeout
        while not until():
            left = deadline - self.wall()
            if left <= 0:
                raise timed_out(timeout, what, self.bus)
            self.node.handle(min(left, HOUSEKEEPING_PERIOD_S))

    def wait_until(self, wall_deadline: float) -> None:
        """Handle messages and housekeeping until the wall clock reaches ``wall_deadline``."""
        while (left := wall_deadline - self.wall()) > 0:
            self.node.handle(min(left, HOUSEKEEPING_PERIOD_S))

    # ---- the phases of the run -----------------------------------------------------------
    @abstractmethod
    def fly(self, budget_s: float) -> None:
        """The flight phase, until every vehicle is ready (ProcessError after ``budget_s``)."""

    def settle(self) -> None:
        """After the mission's telemetry requests, before slot 0."""

    def rejoin(self) -> None:
        """A resumed run takes its vehicles back."""

    def initial_targets(self, n_uav: int) -> np.ndarray | None:
        """The acceleration targets before slot 0's u (None: no target streamed)."""
        return None

    def restore(self, prelude_s: float, flight_s: float, start_slot: int) -> None:
        """A resumed run: the clocks its checkpoint kept."""
        self.prelude_s, self.flight_s = prelude_s, flight_s

    @abstractmethod
    def start_mission(self, start_slot: int, resumed: bool) -> None:
        """Slot ``start_slot`` is the first of this process."""

    @abstractmethod
    def begin_slot(self, t: int) -> None:
        """Wait for / move to the start of slot t."""

    @abstractmethod
    def collect_reports(self, t: int) -> None:
        """Take slot t's reports until the radio ends the slot (or, real time, the deadline)."""

    @abstractmethod
    def after_close(self, t: int) -> None:
        """Slot t's u is computed: hand it to the setpoint stream."""

    @abstractmethod
    def end_slot(self, t: int) -> str | None:
        """The rest of slot t; the named deadline miss, if any."""

    def end_mission(self) -> None:
        """After the last slot: how long the slot loop took."""
        self.loop_s = self.wall() - self._loop_t0


class LockstepClock(SilClock):
    """Sim time moves with the CC's ticks; every wait is for an answer, never for a time."""

    mode, realtime = "lockstep", False
    fleet_on_wall_clock, streams_positions = False, False

    def __init__(self, *args, lockstep_timeout_s: float = math.inf, step_bundles: bool = True,
                 **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.sim_s = 0.0              # sim time of the last tick
        self.lockstep_timeout_s = lockstep_timeout_s
        self.step_bundles = step_bundles
        """Send the rest of a slot (u, the HEARTBEAT polls, the sub-ticks and their setpoints) as
        one :class:`~scc.bus.lockstep.SlotSteps` (False with a bridged endpoint, whose frames take
        another path than the ticks: then a tick and a setpoint round per sub-slot)."""

    @property
    def ticks_per_slot(self) -> int:
        """Ticks (one bus round through every process each) per slot: (t, 0) .. (t, subs-1)."""
        return self.subs

    def now(self) -> float:
        return self.sim_s

    def mission_zero(self) -> float:
        return self.prelude_s

    def fly(self, budget_s: float) -> None:
        node, n = self.node, 0
        while not node.all_ready():
            if self.sim_s > budget_s:
                raise ProcessError(f"flight phase not done after {budget_s:g} s of sim time: "
                                   f"{node.waiting_for()}")
            node.step_fleet()
            node.refresh_views()
            for _ in range(self.subs):
                self.tick(-1, n)
                n += 1
                self.sim_s = prelude_time_s(n, self.subs, self.slot_s)
                node.stream(time_ms=int(round(self.sim_s * 1000)))
        self.prelude_s = self.sim_s

    def restore(self, prelude_s: float, flight_s: float, start_slot: int) -> None:
        super().restore(prelude_s, flight_s, start_slot)
        self.sim_s = self.prelude_s + start_slot * self.slot_s

    def start_mission(self, start_slot: int, resumed: bool) -> None:
        self.start_slot = start_slot
        self._loop_t0 = self.wall()
        if not resumed:
            self.flight_s = self.prelude_s

    def begin_slot(self, t: int) -> None:
        self.sim_s = self.prelude_s + slot_time_s(t, 0, self.subs, self.slot_s)
        self.node.step_fleet()

    def collect_reports(self, t: int) -> None:
        """Wait for the radio to end slot t. Every SLOT_RETRY_S without it the slot's radio
        part is played again (tick, allocation, requests): a vehicle process that
        was restarted after the slot's tick gets it now, and the radio and the vehicles repeat
        a slot identically (same channel, same reports, same deliveries)."""
        timeout = self.lockstep_timeout_s
        deadline = self.wall() + timeout
        while True:
            try:
                self.pump(min(SLOT_RETRY_S, max(deadline - self.wall(), 0.0)), "",
                          lambda: self.node.slot_done(t))
                return
            except ProcessError:
                if self.wall() >= deadline:
                    raise timed_out(timeout, f"the sensing reports of slot {t}", self.bus) from None
            self.tally.count("slot_replayed")
            self.tick(t)
            self.node.replay_slot(t)

    def after_close(self, t: int) -> None:
        """Slot t's u at the slot's time with the HEARTBEAT polls (step 0 of its SlotSteps)."""
        if not self.step_bundles:
            self._close_round(t)

    def _close_round(self, t: int) -> None:
        self.node.stream(time_ms=self.slot_ms(t))
        self.node.poll_heartbeats()

    def end_slot(self, t: int) -> str | None:
        """Sub-ticks 1 .. subs-1 of slot t in sim time, one setpoint round each, so that
        setpoints stream at command_rate_hz in sim time as a real autopilot needs: with step
        bundles, step 0 (u and the polls) and every sub-tick with its round in one message."""
        if not self.step_bundles:
            for sub in range(1, self.subs):
                self.tick(t, sub)
                self.sim_s = self.prelude_s + slot_time_s(t, sub, self.subs, self.slot_s)
                self.node.stream(time_ms=self.slot_ms(t, sub))
            return None
        with self.node.collect() as entries:
            self._close_round(t)
        steps = [(0, tuple(entries))]
        for sub in range(1, self.subs):
            self.sim_s = self.prelude_s + slot_time_s(t, sub, self.subs, self.slot_s)
            with self.node.collect() as entries:
                self.node.stream(time_ms=self.slot_ms(t, sub))
            steps.append((sub, tuple(entries)))
        self.bus.put(self.clock_key, lockstep.SlotSteps(t, tuple(steps)).encode())
        return None


class RealtimeClock(SilClock):
    """Sim time is the wall clock; a slot starts on time and its u must be ready in time."""

    mode, realtime = "realtime", True
    fleet_on_wall_clock, streams_positions = True, True

    def __init__(self, *args, report_deadline_fraction: float = 1.0, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.report_deadline_fraction = report_deadline_fraction
        self.mission_t0 = self.start_wall

    def now(self) -> float:
        return self.wall() - self.start_wall

    def mission_zero(self) -> float:
        return self.mission_t0 - self.start_wall         # a resumed run: its slot clock's

    def fly(self, budget_s: float) -> None:
        self.node.start_streamer()
        try:
            self.pump(budget_s, "the flight phase", self.node.all_ready)
        except ProcessError:
            raise ProcessError(f"flight phase not done after {budget_s:g} s: "
                               f"{self.node.waiting_for()}") from None

    def settle(self) -> None:
        self.wait_until(self.wall() + THIN_SETTLE_S)        # the answers, before slot 0

    def rejoin(self) -> None:
        self.node.start_streamer()

    def initial_targets(self, n_uav: int) -> np.ndarray | None:
        return np.zeros((n_uav, 2))        # at rest until slot 0's u (the batch's u before it)

    def start_mission(self, start_slot: int, resumed: bool) -> None:
        """Slot ``start_slot`` starts now."""
        self.start_slot = start_slot
        t0 = self.wall()
        if not resumed:
            self.flight_s = t0 - self.start_wall
        self.mission_t0 = t0 - start_slot * self.slot_s
        self._loop_t0 = t0

    def slot_start(self, t: int) -> float:
        """Wall time at which slot t starts."""
        return self.mission_t0 + t * self.slot_s

    def begin_slot(self, t: int) -> None:
        self.wait_until(self.slot_start(t))

    def collect_reports(self, t: int) -> None:
        """Until the radio ends slot t or the report deadline passes (then: what arrived);
        what comes after it is late."""
        deadline = self.mission_t0 + (t + self.report_deadline_fraction) * self.slot_s
        try:
            self.pump(max(deadline - self.wall(), 0.0), "", lambda: self.node.slot_done(t))
            self.tally.reports_ms.append((self.wall() - self.slot_start(t)) * 1000)
        except ProcessError:
            pass
        self.node.close_reports()

    def after_close(self, t: int) -> None:
        self.node.targets_ready()           # the streamer sends them now

    def end_slot(self, t: int) -> str | None:
        """Slot t's u is out: how long after the slot's start; past the slot, a named miss."""
        ready = self.wall() - self.slot_start(t)
        self.tally.u_ready_ms.append(ready * 1000)
        if ready <= self.slot_s:
            return None
        self.tally.deadline_misses += 1            # u of slot t left after the slot ended
        miss = f"cc: slot {t} missed its deadline: u ready {ready * 1000:.0f} ms after its start"
        print(miss, file=sys.stderr, flush=True)
        return miss


def clock_for(realtime: bool, sil, slot_s: float, bus: Bus, clock_key: str, tally: SilCounters,
              source: TimeSource = TimeSource()) -> SilClock:
    """The driver of a run (``sil``: the scenario's SIL settings; lockstep bundles a slot's
    steps unless a vehicle is a bridged MAVLink endpoint)."""
    args = (slot_s, protocol.subticks(sil.command_rate_hz, slot_s), bus, clock_key, tally, source)
    if realtime:
        return RealtimeClock(*args, report_deadline_fraction=sil.report_deadline_fraction)
    return LockstepClock(*args, lockstep_timeout_s=sil.lockstep_timeout_s,
                         step_bundles=not any(v.mavlink for v in sil.vehicles))


def next_sample(q: queue.SimpleQueue, timeout: float):
    """One sample from ``q`` within ``timeout`` s, or None."""
    try:
        return q.get(timeout=timeout)
    except queue.Empty:
        return None

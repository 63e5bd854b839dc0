"""The control-centre service: the slotted loop of Fig. 2 against standard MAVLink autopilots.

A run has three parts:

1. **Connect and fly** (:mod:`cc.fleet`): every link's autopilot is identified from its
   HEARTBEAT (ArduPilot or PX4), armed, taken off and flown to its hovering point with standard
   commands and position targets; the CC sends its own HEARTBEAT (MAV_TYPE_GCS) at 1 Hz.
2. **Slots**: per slot, advance the clock, read the channel state, predict and schedule
   (CcCore.plan), publish the blocklength allocation, request sensing from the scheduled
   UAV_A's ranging payload, collect the reports that arrive before the deadline, estimate /
   predict and command every UAV_A (CcCore.close), and stream the acceleration targets
   (u of eq. 11) at ``sil.command_rate_hz``: in sim time in lockstep (sub-slot ticks), from a
   streaming thread in real time. The fleet is watched all along: a vehicle that leaves the
   CC's mode is re-engaged, one out of control too long is reported lost.
3. **Finish**: the final tick, the evaluator's totals, the vehicles' counters, ``metrics.json``
   and ``traces.npz``. ``slots.jsonl`` and ``cc.tlog`` are written as the run goes.

The CC never reads the truth keys, and in the slot loop never an autopilot's own position.
"""
from __future__ import annotations

import json
import math
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc import atomic
from scc.cc_core import CcCore
from scc.engine import alloc_traces
from scc.sil import mavlink_map as mm
from scc.sil import protocol
from scc.sil.geodesy import Origin
from scc.sil.process import Context, ProcessError, freeze_heap, timed_out
from scc.sil.signing import KeyRing

from . import checkpoint
from .checkpoint import CheckpointError, RecordFile, RowLayout
from .fleet import Fleet, FleetError, FlightPlan, Phase, message_interval, request_message, set_mode
from .gcs import GcsOutput
from .links import FrameBuilder, VehicleLinks, together
from .tlog import TlogWriter

HEARTBEAT_PERIOD_S = 1.0
HOUSEKEEPING_PERIOD_S = 0.05
FLIGHT_REPORT_S = 10.0
"""How often the CC says on stderr which vehicles the flight phase still waits for."""
POSITION_STREAM_S = 0.2
"""Real time: the GLOBAL_POSITION_INT interval the CC asks for during the flight phase ..."""
POSITION_REPORTS_PER_S = 500.0
"""... or longer, so that the whole fleet sends at most this many position reports per second
(a 500-vehicle fleet at 5 Hz would put 2500 a second on the radio)."""
MISSION_THINNED = (mavlink2.MAVLINK_MSG_ID_SYS_STATUS, mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                   mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                   mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
"""The streams sil.mission_telemetry_interval_s slows down during the slots."""
THIN_SETTLE_S = 3.0
"""Real time: the CC handles the answers to those requests this long before slot 0 starts."""
FLEET_STEP_S = 0.2
"""Housekeeping steps the flight phase and the mission watch of every vehicle this often."""
STREAM_BUNDLE = 100
"""A round of setpoints goes out in bundles of this many vehicles, the streaming thread giving
way in between: a whole fleet's round held the links for a slot's requests to wait on."""

GROUND_TRUTH_MSG = {"ardupilot": mavlink2.MAVLINK_MSG_ID_SIM_STATE,
                    "px4": mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION}
"""What ArduPilot SITL and PX4 SITL send as their ground truth."""
GROUND_TRUTH_INTERVAL_S = 0.1

END_MISSION_WAIT_S = 5.0
SLOT_RETRY_S = 3.0
"""Lockstep: the radio part of a slot is played again after this long without its end."""

SYNC_PERIOD_S = 1.0
"""The records and the checkpoint are written every slot but fsynced at most this often (wall
time) and at the end: a crash of the CC loses nothing (the page cache outlives the process), a
crash of the machine at most the last SYNC_PERIOD_S of slots (docs/reliability.md)."""

EXIT_VEHICLE_LOST = 3
"""Exit code of the CC (and of ``scc sil``) when a vehicle was lost, unless allowed."""


@dataclass
class SilCounters:
    """What only the SIL service counts (the model's counters are CcCore's tally)."""

    rejected: dict = field(default_factory=dict)
    compute_ms: list = field(default_factory=list)
    reports_ms: list = field(default_factory=list)   # real time: slot start -> all reports in
    u_ready_ms: list = field(default_factory=list)   # real time: slot start -> its u sent
    deadline_misses: int = 0

    def count(self, reason: str, n: int = 1) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + n


class ControlCentre:
    def __init__(self, ctx: Context, out: Path, realtime: bool, gcs: str | None = None,
                 ring: KeyRing | None = None, resume: bool = False) -> None:
        self.ctx, self.out, self.realtime = ctx, out, realtime
        w, sc = ctx.world, ctx.scenario
        self.w, self.sc = w, sc
        self.core = CcCore(w)
        k = ctx.keys
        out.mkdir(parents=True, exist_ok=True)
        self.resumed = resume and checkpoint.find(out) is not None
        self.tlog = TlogWriter(out / "cc.tlog", append=self.resumed)
        self.links = VehicleLinks(ctx.bus, k, range(1, w.n_uav + 1), self.tlog, ring)
        self.fleet = Fleet(w.n_uav, FlightPlan(Origin.of(sc), w.hps, sc.geometry.altitude_m,
                                               sc.sil.arrival_tolerance_m),
                           sc.sil.vehicle_lost_s,
                           {v.uav: v.sysid for v in sc.sil.vehicles if v.sysid is not None})
        self.gcs = GcsOutput(gcs, self.from_gcs) if gcs else None
        self.external_autopilots = [v.uav for v in sc.sil.vehicles if v.mavlink and v.clock == "wall"]
        self.subs = protocol.subticks(sc.sil.command_rate_hz, sc.dynamics.slot_s)
        self.step_bundles = not any(v.mavlink for v in sc.sil.vehicles)   # lockstep: SlotSteps
        self.texts = mm.StatusTextAssembler()
        self.assembler = mm.SensingAssembler(
            {j + 1: [int(b) + 1 for b in w.triples[j]] for j in range(w.n_uav)})
        self.tally = SilCounters()
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        for key in (k.cc_rx(), k.link_csi(), k.link_slot_done(), k.link_stats(), k.eval_errors(),
                    k.eval_summary(), k.uav_stats_all()):
            ctx.bus.subscribe_queue(key, self.q)
        self.reports: dict[int, mm.SensingReport] = {}
        self.targets: np.ndarray | None = None     # u per UAV_A once the mission has started
        self.mission_t = 0                          # the slot the targets belong to
        self.eval_summary: protocol.EvalSummary | None = None
        self.ue_errors: dict[int, np.ndarray] = {}
        self.csi: dict[int, np.ndarray] = {}
        self.done_slots: set[int] = set()
        self.link_counts: dict = {}
        self.link_final = False                       # link_counts are the radio's last word
        self.vehicle_stats: dict[int, dict] = {}
        self.layout = _row_layout(w)
        self.start_slot = 0                           # the first slot this process runs
        self.sim_s = 0.0                              # lockstep: sim time of the last tick
        self.t0 = time.monotonic()
        self.last_beat = -HEARTBEAT_PERIOD_S
        self.beats: dict[int, float] = {}             # the last HEARTBEAT sent to each vehicle
        self.streaming = False                        # real time: the setpoint thread runs
        self.last_housekeeping = -HOUSEKEEPING_PERIOD_S
        self.last_fleet_step = -FLEET_STEP_S
        self.last_report = time.monotonic()
        self.in_mission = False
        self.mission_over = False
        self.prelude_s = self.flight_s = 0.0
        self.resumes = 0
        self.last_sync = -SYNC_PERIOD_S               # wall time of the last fsync of the records
        self.fleet_restore: dict = {}
        self.open_records()
        self._stop = threading.Event()
        self.new_targets = threading.Event()

    # ---- clocks ---------------------------------------------------------------------------
    def now(self) -> float:
        """The mission clock: sim time in lockstep, wall time since start in real time."""
        return time.monotonic() - self.t0 if self.realtime else self.sim_s

    def tick(self, slot: int, sub: int = 0, final: bool = False) -> None:
        """Publish a clock tick (through the link emulator, after every command sent before)."""
        self.ctx.bus.put(self.ctx.keys.clock(), protocol.Tick(slot, sub, final).encode())

    # ---- transport ------------------------------------------------------------------------
    def send(self, j: int, build: FrameBuilder, attachment: bytes | None = None) -> None:
        self.links.send(j, build, attachment)

    def pump(self, timeout: float, what: str, until) -> None:
        """Handle incoming messages (and housekeeping) until ``until()`` holds (or time out)."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise timed_out(timeout, what, self.ctx.bus)
            self.housekeeping()
            try:
                sample = self.q.get(timeout=min(left, HOUSEKEEPING_PERIOD_S))
            except queue.Empty:
                continue
            self.dispatch(sample)

    def dispatch(self, sample) -> None:
        """Route one received sample; a malformed one is dropped and counted, never raised."""
        k, w = self.ctx.keys, self.w
        key, data = sample.key, sample.payload
        try:
            if key == k.link_csi():
                csi = protocol.Csi.decode(data, key, w.n_beacon)
                self.csi[csi.slot] = csi.gain
            elif key == k.link_slot_done():
                done = protocol.SlotDone.decode(data, key)
                self.done_slots.add(done.slot)
                if not self.link_final:
                    self.link_counts = dict(done.counts)
            elif key == k.link_stats():                  # the radio's counters at the end
                self.link_counts = protocol.decode_counters(data, key)
                self.link_final = True
            elif key == k.eval_errors():
                errs = protocol.UeErrors.decode(data, key, w.n_ue)
                self.ue_errors[errs.slot] = errs.errors
                self.error_file.append(np.concatenate([[errs.slot], errs.errors]))
            elif key == k.eval_summary():
                self.eval_summary = protocol.EvalSummary.decode(data, key)
            elif key.endswith("/stats"):
                j = k.parse_uav_key(key)[0]
                self.vehicle_stats[j] = protocol.decode_counters(data, key)
            elif key == k.cc_rx():
                for j, frames, _ in protocol.LinkBundle.decode(data, key, w.n_uav).entries:
                    self.on_frames(j, self.links.receive(j, frames))
            else:
                raise ValueError(f"{key}: not a key the CC reads")
        except ValueError as err:            # ProtocolError and bad keys
            self.tally.count("bad_input")
            print(f"cc: dropped {err}", file=sys.stderr, flush=True)

    def on_frames(self, j: int, msgs: list) -> None:
        for msg in msgs:
            if msg.get_srcComponent() == mm.SENSING_COMPONENT_ID:
                part = mm.decode_sensing_part(msg)
                if part is not None:
                    rep = self.assembler.accept_part(replace(part, uav=j))
                    if rep is not None:
                        self.reports[rep.uav] = rep
                continue
            if self.gcs is not None:
                self.gcs.forward(msg)
            self.fleet.on_message(j, msg, time.monotonic())
            if msg.get_type() == "STATUSTEXT":
                st = self.texts.accept(msg)
                if st is not None:
                    self.tally.count("statustext")
                    print(f"cc: UAV_A {j}: {st.text}", file=sys.stderr, flush=True)

    def from_gcs(self, frame: bytes, target_system: int) -> None:
        """A ground station's frame: to every vehicle with that system id (0: to all)."""
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                if target_system in (0, view.sysid):
                    self.links.forward(j, frame)

    # ---- housekeeping ---------------------------------------------------------------------
    def housekeeping(self) -> None:
        """1 Hz HEARTBEAT to every vehicle (and the GCS); the fleet's flight phase and watch."""
        wall = time.monotonic()
        if wall - self.last_housekeeping < HOUSEKEEPING_PERIOD_S:
            return
        self.last_housekeeping = wall
        if wall - self.last_beat >= HEARTBEAT_PERIOD_S:
            self.last_beat = wall
            # a vehicle streamed in real time gets its HEARTBEAT inside a setpoint datagram;
            # the others (and any the stream missed) here
            late = HEARTBEAT_PERIOD_S + (1.5 / self.sc.sil.command_rate_hz if self.streaming else 0.0)
            with self.links.bundle():
                for j in self.links:
                    if wall - self.beats.get(j, -math.inf) >= late:
                        self.beats[j] = wall
                        self.send(j, _gcs_heartbeat)
            if self.gcs is not None:
                self.gcs.heartbeat()
        if ((self.realtime or self.in_mission) and not self.mission_over
                and wall - self.last_fleet_step >= FLEET_STEP_S):
            self.last_fleet_step = wall
            self.step_fleet()
        if not self.in_mission and wall - self.last_report >= FLIGHT_REPORT_S:
            self.last_report = wall
            waiting = self.fleet.waiting_for()
            if waiting:
                print(f"cc: flight phase: waiting for {waiting}", file=sys.stderr, flush=True)

    def step_fleet(self) -> None:
        now, wall = self.now(), time.monotonic()
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                for build in self.fleet.step(view, now, wall):
                    self.send(j, build)

    # ---- connect and fly ------------------------------------------------------------------
    def connect(self) -> None:
        """Wait for every vehicle's HEARTBEAT; ask for position telemetry for the flight."""
        self.pump(self.sc.sil.connect_timeout_s, "a HEARTBEAT from every UAV_A",
                  lambda: all(v.flavour is not None for v in self.fleet.views.values()))
        with self.links.bundle():
            if self.realtime:
                for j, view in self.fleet.views.items():
                    self.send(j, message_interval(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                                  self.position_interval_s()))
            for j in self.external_autopilots:  # their SITL's ground truth, for the bridge's tap
                view = self.fleet.views[j]
                msg_id = GROUND_TRUTH_MSG[view.flavour.name]
                self.send(j, message_interval(view, msg_id, GROUND_TRUTH_INTERVAL_S))

    def thin_telemetry(self) -> None:
        """From slot 0 the CC needs only HEARTBEAT (the mission watch) from a vehicle: with
        ``sil.mission_telemetry_interval_s`` set (and no ground station attached) it asks each
        for its status and position streams at that interval."""
        interval = self.sc.sil.mission_telemetry_interval_s
        if interval is None or self.gcs is not None:
            return
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                if view.sysid is not None:               # the five requests in one datagram
                    self.send(j, together(*(message_interval(view, msg_id, interval)
                                            for msg_id in MISSION_THINNED)))
        if self.realtime:
            self.wait_until(time.monotonic() + THIN_SETTLE_S)   # their answers, before slot 0

    def position_interval_s(self) -> float:
        """The GLOBAL_POSITION_INT interval of the flight phase (see POSITION_REPORTS_PER_S)."""
        return max(POSITION_STREAM_S, self.w.n_uav / POSITION_REPORTS_PER_S)

    def fly(self) -> None:
        """The flight phase: every vehicle armed, airborne and at its hovering point."""
        budget = self.sc.sil.flight_timeout_s
        if self.realtime:
            self._start_streamer()
            try:
                self.pump(budget, "the flight phase", self.fleet.all_ready)
            except ProcessError:
                raise ProcessError(f"flight phase not done after {budget:g} s: "
                                   f"{self.fleet.waiting_for()}") from None
            return
        n = 0
        while not self.fleet.all_ready():           # lockstep: the flight phase in sim time
            if self.sim_s > budget:
                raise ProcessError(f"flight phase not done after {budget:g} s of sim time: "
                                   f"{self.fleet.waiting_for()}")
            self.step_fleet()
            self.refresh_views()
            for _ in range(self.subs):
                self.tick(-1, n)
                n += 1
                self.sim_s = n * self.sc.dynamics.slot_s / self.subs
                self.stream(time_ms=int(round(self.sim_s * 1000)))
        self.prelude_s = self.sim_s

    def refresh_views(self) -> None:
        """Lockstep: ask every vehicle not ready for its HEARTBEAT and position, wait for both."""
        want = {j: v for j, v in self.fleet.views.items() if v.phase is not Phase.READY}
        seen = {j: (v.last_heartbeat, id(v.position)) for j, v in want.items()}
        with self.links.bundle():
            for j, view in want.items():
                self.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
                self.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))

        def answered() -> bool:
            return all(v.last_heartbeat != seen[j][0] and id(v.position) != seen[j][1]
                       for j, v in want.items())
        self.pump(self.sc.sil.lockstep_timeout_s, "HEARTBEAT and GLOBAL_POSITION_INT answers", answered)

    # ---- streaming ------------------------------------------------------------------------
    def stream(self, time_ms: int) -> None:
        """One setpoint to every vehicle that needs one: the position target in transit, the
        acceleration target u of eq. (11) in the mission. In real time a vehicle's 1 Hz
        HEARTBEAT rides in the same datagram (one message instead of two on the radio: a fleet
        of hundreds would otherwise double the radio's messages once a second)."""
        wall = time.monotonic()
        views = list(self.fleet.views.items())
        for first in range(0, len(views), STREAM_BUNDLE):
            if first:
                time.sleep(0)               # the main thread may send between two bundles
            with self.links.bundle():
                for j, view in views[first:first + STREAM_BUNDLE]:
                    build = self._setpoint(j, view, time_ms, wall)
                    if build is not None:
                        self.send(j, build)

    def _setpoint(self, j: int, view, time_ms: int, wall: float) -> FrameBuilder | None:
        """What vehicle j is streamed now (None: nothing)."""
        if view.sysid is None:
            return None
        if self.fleet.streams_position(view):
            build = self.fleet.plan.position_target(j, view.sysid, time_ms)
        elif self.targets is not None:
            ax, ay = float(self.targets[j - 1, 0]), float(self.targets[j - 1, 1])
            build = (lambda mav, s=view.sysid, x=ax, y=ay:
                     mm.encode_accel_target(mav, s, time_ms, x, y))
        else:
            return None
        if self.streaming and wall - self.beats.get(j, -math.inf) >= HEARTBEAT_PERIOD_S:
            self.beats[j] = wall
            build = together(_gcs_heartbeat, build)
        return build

    def _start_streamer(self) -> None:
        self.streaming = True
        threading.Thread(target=self._stream_loop, daemon=True, name="setpoints").start()

    def _stream_loop(self) -> None:
        """Real time: setpoints at command_rate_hz on their own thread (no gap from the loop).
        New targets (:attr:`new_targets`, set when a slot's u is computed) go out at once and
        the period starts again from them: at a low rate (a large fleet's 2 Hz) u would
        otherwise wait up to half a slot and reach the vehicle after the slot it is for."""
        period = 1.0 / self.sc.sil.command_rate_hz
        nxt = time.monotonic()
        while not self._stop.is_set():
            try:
                self.stream(time_ms=int(self.now() * 1000))
            except RuntimeError:
                if self.ctx.bus.closed:            # the run ended (or failed) under this thread
                    return
                raise
            nxt = max(nxt + period, time.monotonic() - period)
            if self.new_targets.wait(max(0.0, nxt - time.monotonic())):
                self.new_targets.clear()
                nxt = time.monotonic()

    # ---- one slot -------------------------------------------------------------------------
    def run_slot(self, t: int, t0: float) -> dict:
        sc, w = self.sc, self.w
        slot_ms = int(round(t * sc.dynamics.slot_s * 1000))
        self.tick(t)
        self.pump(sc.sil.lockstep_timeout_s, f"channel state of slot {t}", lambda: t in self.csi)
        c0 = time.perf_counter()
        gain = np.asarray(self.csi.pop(t), dtype=float)
        na = w.n_uav
        plan = self.core.plan(t, gain)
        phi, theta = plan.phi.copy(), plan.theta
        compute = time.perf_counter() - c0
        links = [(j + 1, kk, float(theta[j, kk])) for j in range(na) if phi[j] for kk in range(3)]
        self.assembler.set_slot(slot_ms)
        self.reports = {}
        self.request_sensing(t, links, phi)
        if self.realtime:
            deadline = t0 + (t + sc.sil.report_deadline_fraction) * sc.dynamics.slot_s
            try:
                self.pump(max(deadline - time.monotonic(), 0.0), "", lambda: t in self.done_slots)
                self.tally.reports_ms.append((time.monotonic() - t0 - t * sc.dynamics.slot_s) * 1000)
            except ProcessError:
                pass                                     # the deadline: use what arrived
            self.assembler.close()                       # what comes after it is late
        else:
            self.await_slot_done(t, links, phi)
        success = np.zeros(na, np.bool_)
        ranges, kin = np.zeros((na, 3)), np.zeros((na, 4))
        for uav, rep in self.reports.items():
            j = uav - 1
            if not phi[j]:
                self.tally.count("unrequested_report")
                continue
            success[j] = True
            ranges[j] = [rep.ranges[int(b) + 1] for b in w.triples[j]]
            kin[j] = [*rep.velocity, *rep.acceleration]
        c1 = time.perf_counter()
        u = self.core.close(success, ranges, kin).u.copy()
        compute += time.perf_counter() - c1
        self.tally.compute_ms.append(compute * 1000)
        self.targets, self.mission_t = u, t
        if self.realtime:
            self.new_targets.set()                       # the streamer sends them now
        row = self.core.trace_row()
        exp_mse = row["exp_mse"]
        self.records.write(json.dumps({
            "slot": t, "scheduled": [int(j) + 1 for j in np.flatnonzero(phi)],
            "succeeded": [int(j) + 1 for j in np.flatnonzero(row["success"])],
            "symbols": float(row["symbols"].sum()), "max_expected_mse": float(exp_mse.max()),
            "failing_ues": [int(m) + 1 for m in np.flatnonzero(exp_mse > sc.positioning.mse_req_m2)],
            "u": u.tolist()}).encode() + b"\n")
        return row

    def await_slot_done(self, t: int, links: list, phi: np.ndarray) -> None:
        """Lockstep: wait for the radio to end slot t. Every SLOT_RETRY_S without it the slot's
        radio part is played again (tick, allocation, requests): a vehicle process that was
        restarted after the slot's tick gets it now, and the radio and the vehicles repeat a
        slot identically (same channel, same reports, same deliveries)."""
        deadline = time.monotonic() + self.sc.sil.lockstep_timeout_s
        while True:
            try:
                self.pump(min(SLOT_RETRY_S, max(deadline - time.monotonic(), 0.0)), "",
                          lambda: t in self.done_slots)
                self.csi.pop(t, None)                 # a replay's CSI (the same)
                return
            except ProcessError:
                if time.monotonic() >= deadline:
                    raise timed_out(self.sc.sil.lockstep_timeout_s, f"the sensing reports of slot {t}",
                                    self.ctx.bus) from None
            self.tally.count("slot_replayed")
            self.tick(t)
            self.request_sensing(t, links, phi)

    def request_sensing(self, t: int, links: list, phi: np.ndarray) -> None:
        """Slot t's allocation to the radio and a sensing request to every scheduled payload."""
        k, bus = self.ctx.keys, self.ctx.bus
        slot_ms = int(round(t * self.sc.dynamics.slot_s * 1000))
        bus.put(k.link_alloc(), protocol.Alloc(t, tuple(links)).encode())
        attachment = protocol.slot_attachment(t)             # the radio knows a lost request
        with self.links.bundle():
            for j in np.flatnonzero(phi):
                uav = int(j) + 1
                sysid = self.fleet.views[uav].sysid
                self.send(uav, lambda mav, s=sysid: mm.encode_request_sensing(
                    mav, s, slot_ms, target_component=mm.SENSING_COMPONENT_ID), attachment=attachment)

    def poll_heartbeats(self) -> None:
        """Lockstep: ask every vehicle for its HEARTBEAT each slot, so the mission watch sees a
        mode change within a slot of sim time however fast the run goes (housekeeping HEARTBEATs
        come on the wall clock)."""
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                self.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
                if view.phase not in (Phase.READY, Phase.REENGAGING, Phase.CONNECTING):
                    # flying the phase again (a restarted vehicle): where it is, for the next step
                    self.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))

    def substeps(self, t: int) -> None:
        """Lockstep: the rest of slot t in sim time: u at the slot's close with the HEARTBEAT
        requests, then one tick and one setpoint per sub-slot, so that setpoints stream at
        command_rate_hz in sim time as a real autopilot needs. With every vehicle on the radio
        (no bridged endpoint) all of it goes to the radio as one protocol.SlotSteps."""
        dt = self.sc.dynamics.slot_s
        ms = [int(round((t + sub / self.subs) * dt * 1000)) for sub in range(self.subs)]
        if not self.step_bundles:
            self.stream(time_ms=ms[0])
            self.poll_heartbeats()
            for sub in range(1, self.subs):
                self.tick(t, sub)
                self.sim_s = self.prelude_s + (t + sub / self.subs) * dt
                self.stream(time_ms=ms[sub])
            return
        with self.links.collect() as entries:
            self.stream(time_ms=ms[0])
            self.poll_heartbeats()
        steps = [(0, tuple(entries))]
        for sub in range(1, self.subs):
            self.sim_s = self.prelude_s + (t + sub / self.subs) * dt
            with self.links.collect() as entries:
                self.stream(time_ms=ms[sub])
            steps.append((sub, tuple(entries)))
        self.ctx.bus.put(self.ctx.keys.clock(), protocol.SlotSteps(t, tuple(steps)).encode())

    def wait_until(self, t_next: float) -> None:
        """Real time: handle messages and housekeeping until the next slot starts."""
        while (left := t_next - time.monotonic()) > 0:
            self.housekeeping()
            try:
                self.dispatch(self.q.get(timeout=min(left, HOUSEKEEPING_PERIOD_S)))
            except queue.Empty:
                pass

    # ---- the run --------------------------------------------------------------------------
    def run(self, slots: int) -> dict:
        if self.start_slot > slots:
            raise ProcessError(f"--resume: the checkpoint is at slot {self.start_slot - 1}, "
                               f"but the run has {slots} slots")
        try:
            self.connect()
            if self.resumed:
                self.rejoin()
            else:
                self.fly()
                if self.realtime:         # at rest until slot 0's u (the batch's u before it)
                    self.targets = np.zeros((self.w.n_uav, 2))
        except FleetError as err:
            raise ProcessError(str(err)) from None
        self.thin_telemetry()
        self.in_mission = True
        freeze_heap()                     # the flight phase's state: never scanned in a slot
        dt = self.sc.dynamics.slot_s
        t0 = time.monotonic()
        if not self.resumed:
            self.flight_s = t0 - self.t0 if self.realtime else self.prelude_s
        t0 -= self.start_slot * dt if self.realtime else 0.0     # real time: slot start_slot starts now
        try:
            for t in range(self.start_slot, slots):
                if self.realtime:
                    self.wait_until(t0 + t * dt)
                else:
                    self.sim_s = self.prelude_s + t * dt
                    self.step_fleet()
                row = self.run_slot(t, t0)
                if not self.realtime:
                    self.substeps(t)
                else:
                    ready = time.monotonic() - t0 - t * dt
                    self.tally.u_ready_ms.append(ready * 1000)
                    if ready > dt:
                        self.tally.deadline_misses += 1  # u of slot t left after the slot ended
                        print(f"cc: slot {t} missed its deadline: u ready {ready * 1000:.0f} ms "
                              f"after its start", file=sys.stderr, flush=True)
                self.commit(t, row, durable=t == slots - 1)
        finally:
            self._stop.set()
            self.new_targets.set()                          # wake the streamer to end
        self.loop_s = time.monotonic() - t0 - (self.start_slot * dt if self.realtime else 0.0)
        self.fleet.close_mission(self.now())
        self.mission_over = True                        # no re-engagement from here on
        self.tick(slots)                                # the last move, on u of the last slot
        self.end_mission()
        self.tick(slots, final=True)                    # counters, and the processes end
        self.pump(self.sc.sil.lockstep_timeout_s, "the evaluator's summary",
                  lambda: self.eval_summary is not None)
        try:
            self.pump(5.0, "", lambda: len(self.vehicle_stats) == self.w.n_uav and self.link_final)
        except ProcessError:
            pass                                         # an external autopilot does not report
        return self.finish(slots)

    def end_mission(self) -> None:
        """Leave every vehicle hovering in its flavour's hold mode (LOITER / AUTO.LOITER), as a
        ground station would, and wait (a few seconds at most) until they say they are."""
        views = {j: v for j, v in self.fleet.views.items() if v.flavour is not None and v.sysid is not None}
        self.targets = None                             # no more acceleration targets
        with self.links.bundle():
            for j, view in views.items():
                self.send(j, set_mode(view, view.flavour.hold_mode))
                self.send(j, request_message(view, mavlink2.MAVLINK_MSG_ID_HEARTBEAT))
        try:
            self.pump(END_MISSION_WAIT_S, "", lambda: all(v.mode == v.flavour.hold_mode for v in views.values()))
        except ProcessError:
            held = sum(v.mode == v.flavour.hold_mode for v in views.values())
            print(f"cc: {held} of {len(views)} vehicles confirmed their hold mode at the end",
                  file=sys.stderr, flush=True)

    def finish(self, slots: int) -> dict:
        ev, ty = self.eval_summary, self.tally
        m = self.core.metrics(slots, self.ctx.seed, errors=ev.__dict__)
        compute = _median_p99(ty.compute_ms)
        m["sil"] = {"mode": "realtime" if self.realtime else "lockstep",
                    "cc_compute_ms_median": compute["median"], "cc_compute_ms_p99": compute["p99"],
                    "reports_in_ms": ({**_median_p99(ty.reports_ms), "in_time": len(ty.reports_ms),
                                       "slots": len(ty.compute_ms)} if self.realtime else None),
                    "u_ready_ms": ({**_median_p99(ty.u_ready_ms), "max": max(ty.u_ready_ms, default=None)}
                                   if self.realtime else None),
                    "deadline_misses": ty.deadline_misses,
                    "resumes": self.resumes,
                    "slot_loop_s": self.loop_s,
                    "flight_phase_s": round(self.flight_s, 3),
                    "fleet": self.fleet.summary(),
                    "link": self.link_counts,
                    "gcs": dict(self.gcs.counts) if self.gcs is not None else None,
                    "vehicles": {str(j): {k: v for k, v in c.items() if v}
                                 for j, c in sorted(self.vehicle_stats.items())},
                    "rejected": {**ty.rejected,
                                 **{f"frame_{k}": v for k, v in self.links.parse_errors().items() if v},
                                 **{f"report_{k}": v for k, v in self.assembler.rejected.items() if v},
                                 **({"report_parts_late": self.assembler.late_parts}
                                    if self.assembler.late_parts else {})}}
        traces = alloc_traces(slots, self.w)
        for i, flat in enumerate(self.row_file.read()):
            for key, v in self.layout.unflatten(flat).items():
                traces[key][i] = v
        for slot, errs in self.ue_errors.items():
            if 0 <= slot < slots:
                traces["ils_err"][slot] = errs
        traces.pop("x")                                  # truth: not the CC's to know
        np.savez_compressed(self.out / "traces.npz", **traces)
        atomic.write_text(self.out / "metrics.json", json.dumps(m, indent=2) + "\n")
        self.sync_records()
        self.tlog.close()
        for f in (self.records, self.row_file, self.error_file):
            f.close()
        return m

    # ---- durable records, checkpoint and resume ---------------------------------------------
    def open_records(self) -> None:
        """slots.jsonl, cc.rows and cc.ue_errors: afresh, or (resume) cut to the checkpoint
        and the state restored from it (see :mod:`cc.checkpoint`)."""
        out, w = self.out, self.w
        if not self.resumed:
            self.records = open(out / "slots.jsonl", "wb", buffering=0)   # one line per slot
            self.row_file = RecordFile(out / checkpoint.ROWS, self.layout.width)
            self.error_file = RecordFile(out / checkpoint.UE_ERRORS, 1 + w.n_ue)
            return
        path = checkpoint.find(out)
        try:
            arrays, meta = checkpoint.read(path)
            checkpoint.check_matches(meta, self.run_identity(), path)
            self.row_file = RecordFile(out / checkpoint.ROWS, self.layout.width, keep=meta["rows"])
            self.error_file = RecordFile(out / checkpoint.UE_ERRORS, 1 + w.n_ue, keep=meta["ue_errors"])
            self.records = open(out / "slots.jsonl", "r+b", buffering=0)
        except (CheckpointError, OSError) as err:
            raise ProcessError(f"--resume: {err}") from None
        self.records.truncate(meta["jsonl_bytes"])
        self.records.seek(0, os.SEEK_END)
        self.restore(arrays, meta)

    def run_identity(self) -> dict:
        """What a checkpoint must share with this run to be resumed by it."""
        sc = self.sc
        return {"scenario": sc.name, "scheme": sc.scheme.name, "seed": self.ctx.seed,
                "n_uav": self.w.n_uav, "n_ue": self.w.n_ue, "realtime": self.realtime}

    def commit(self, t: int, row: dict, durable: bool = False) -> None:
        """End of slot t: its records written, then the checkpoint replaced atomically (what a
        killed CC resumes from: the page cache outlives the process). Durable against a machine
        crash (fsync) every SYNC_PERIOD_S of wall time and when ``durable`` (the last slot)."""
        self.row_file.append(self.layout.flatten(row))
        wall = time.monotonic()
        durable = durable or wall - self.last_sync >= SYNC_PERIOD_S
        if durable:
            self.last_sync = wall
            self.sync_records()
        else:
            self.tlog.flush()
        core, ty, now = self.core, self.core.tally, self.now()
        fleet = {str(j): v.mission_record(now) for j, v in self.fleet.views.items()}
        meta = {**self.run_identity(), "slot": t, "jsonl_bytes": self.records.tell(),
                "rows": self.row_file.count, "ue_errors": self.error_file.count,
                "seq": self.links.seq, "prelude_s": self.prelude_s, "flight_s": self.flight_s,
                "rejected": self.tally.rejected, "deadline_misses": self.tally.deadline_misses,
                "link_counts": self.link_counts, "fleet": fleet, "resumes": self.resumes}
        arrays = {"xbar": core.state.xbar, "e": core.state.e, "compute_ms": np.array(self.tally.compute_ms),
                  **{f"tally_{name}": getattr(ty, name) for name in ty._fields}}
        checkpoint.write(self.out / checkpoint.CHECKPOINT, arrays, meta, durable=durable)

    def sync_records(self) -> None:
        """slots.jsonl, the rows, the UE errors and the tlog on disk (fsync)."""
        for f in (self.records, self.row_file, self.error_file):
            os.fsync(f.fileno())
        self.tlog.sync()

    def restore(self, arrays: dict, meta: dict) -> None:
        """Take the checkpoint's state: the model, the tally, the counters and the clocks."""
        core, ty = self.core, self.core.tally
        core.state.xbar[:] = arrays["xbar"]
        core.state.e[:] = arrays["e"]
        for name in ty._fields:
            getattr(ty, name)[:] = arrays[f"tally_{name}"]
        core.slot = int(meta["slot"])
        self.start_slot = core.slot + 1
        self.links.seq = int(meta["seq"])
        self.prelude_s, self.flight_s = float(meta["prelude_s"]), float(meta["flight_s"])
        self.sim_s = self.prelude_s + self.start_slot * self.sc.dynamics.slot_s
        self.tally.rejected = dict(meta["rejected"])
        self.tally.deadline_misses = int(meta["deadline_misses"])
        self.tally.compute_ms = [float(v) for v in arrays["compute_ms"]]
        self.link_counts = dict(meta["link_counts"])
        self.resumes = int(meta["resumes"]) + 1
        self.fleet_restore = meta["fleet"]
        for rec in self.error_file.read():
            self.ue_errors[int(rec[0])] = rec[1:]
        print(f"cc: resumed after slot {core.slot} ({self.row_file.count} slots on record)",
              file=sys.stderr, flush=True)

    def rejoin(self) -> None:
        """Resume: the vehicles are flying the mission; take them back as ready, with their
        counters (the watch re-engages any that left the CC's mode while the CC was down)."""
        now = self.now()
        for j, view in self.fleet.views.items():
            view.restore_mission(self.fleet_restore.get(str(j), {}), now)
            view.phase, view.phase_since = Phase.READY, now
        if self.realtime:
            self._start_streamer()


def _median_p99(values: list) -> dict:
    """Median and 99th percentile of per-slot figures (None without any). ``reports_in_ms``:
    when a slot's last report part was in (ms after the slot started), over the ``in_time``
    slots where that happened before the report deadline, of ``slots``. ``u_ready_ms``: when the
    slot's u was computed and handed to the streamer (after the slot's length: a missed
    deadline)."""
    a = np.array(values, dtype=float)
    return {"median": float(np.median(a)) if a.size else None,
            "p99": float(np.percentile(a, 99)) if a.size else None}


def _row_layout(w) -> RowLayout:
    """The layout of CcCore.trace_row for world `w` (the traces' fields the CC knows)."""
    one = alloc_traces(1, w)
    return RowLayout.of({k: v[0] for k, v in one.items() if k not in ("x", "ils_err")})


def _gcs_heartbeat(mav: mm.Mav) -> bytes:
    """The CC's HEARTBEAT: a ground station (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID)."""
    return mm.pack(mav, mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID,
                                             0, 0, mavlink2.MAV_STATE_ACTIVE))

"""The control-centre service: the slotted loop of Fig. 2 against standard MAVLink autopilots.

:class:`ControlCentre` tells a run's story; each concern is a part of its own:

1. **Connect and fly** (:mod:`cc.fleet`, what is sent when: :mod:`cc.fleet_commands`): every
   link's autopilot is identified from its HEARTBEAT (ArduPilot or PX4), armed, taken off and
   flown to its hovering point with standard commands and position targets; the CC sends its
   own HEARTBEAT (MAV_TYPE_GCS) at 1 Hz.
2. **Slots**: per slot the clock (:mod:`cc.clock`, lockstep or real time) starts the slot, the
   slot round (:mod:`cc.slot_round`) plans it from the channel state (CcCore.plan), the
   allocation and the sensing requests go out, the reports are taken until the radio ends the
   slot (or the report deadline), the round closes the slot (CcCore.close) and the acceleration
   targets (u of eq. 11) are streamed at ``sil.command_rate_hz`` (:mod:`cc.streaming`). The
   fleet is watched all along: a vehicle that leaves the CC's mode is re-engaged, one out of
   control too long is reported lost. Each slot's records and checkpoint: :mod:`cc.recorder`.
3. **Finish**: the final tick, the evaluator's totals, the vehicles' counters, ``metrics.json``
   and ``traces.npz``. ``slots.jsonl`` and ``cc.tlog`` are written as the run goes.

The CC never reads the truth keys, and in the slot loop never an autopilot's own position.
"""
from __future__ import annotations

import queue
import sys
from pathlib import Path

from scc.cc_core import CcCore
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import Message
from scc.mavlink.signing import KeyRing
from scc.node import Context, ProcessError, freeze_heap

from .clock import HOUSEKEEPING_PERIOD_S, TimeSource, clock_for, next_sample
from .counters import SilCounters
from .fleet import Fleet, FleetError
from .fleet_commands import FleetCommands
from .flight_plan import FlightPlan
from .gcs import GcsOutput
from .heartbeats import HeartbeatSchedule
from .inbox import Inbox
from .links import VehicleLinks
from .recorder import Recorder, RunState, sil_section
from .slot_round import SensingRequests, SlotRound
from .streaming import SetpointStream
from .tlog import TlogWriter

FLEET_STEP_S = 0.2
"""Housekeeping steps the flight phase and the mission watch of every vehicle this often."""

EXIT_VEHICLE_LOST = 3
"""Exit code of the CC (and of ``scc sil``) when a vehicle was lost, unless allowed."""


class ControlCentre:
    """One CC run: connect, fly the fleet to its hovering points, run the slots, end the
    mission. ``realtime`` picks the clock driver; ``source`` is where it reads the wall clock."""

    def __init__(self, ctx: Context, out: Path, realtime: bool, gcs: str | None = None,
                 ring: KeyRing | None = None, resume: bool = False,
                 source: TimeSource = TimeSource()) -> None:
        self.ctx, w, sc, k = ctx, ctx.world, ctx.scenario, ctx.keys
        self.w, self.sc = w, sc
        self.core = CcCore(w)
        self.tally = SilCounters()
        self.clock = clock_for(realtime, sc.sil, sc.dynamics.slot_s, ctx.bus, k.clock(), self.tally, source)
        self.recorder = Recorder(out, w, self.run_identity(), resume)
        self.resumed = self.recorder.resumed
        self.tlog = TlogWriter(out / "cc.tlog", append=self.resumed)
        self.links = VehicleLinks(ctx.bus, k, range(1, w.n_uav + 1), self.tlog, ring)
        self.fleet = Fleet(w.n_uav, FlightPlan(Origin.of(sc), w.hps, sc.geometry.altitude_m,
                                               sc.sil.arrival_tolerance_m),
                           sc.sil.vehicle_lost_s,
                           {v.uav: v.sysid for v in sc.sil.vehicles if v.sysid is not None},
                           report=lambda line: print(line, file=sys.stderr, flush=True))
        self.gcs = (GcsOutput(gcs, self.from_gcs, ring.gcs_key() if ring is not None else None)
                    if gcs else None)
        self.round = SlotRound(self.core, self.tally)
        self.setpoints = SetpointStream(self.links, self.fleet, sc.sil.command_rate_hz,
                                        self.clock.wall, self.clock.now, lambda: ctx.bus.closed)
        self.inbox = Inbox(w, k, self.links, self.round, self.fleet, self.recorder, self.tally,
                           self.gcs, self.clock.wall)
        self.commands = FleetCommands(self.links, self.fleet, self.clock, sc.sil, ctx.bus)
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        for key in (k.cc_rx(), k.link_csi(), k.link_slot_done(), k.link_stats(), k.eval_errors(),
                    k.eval_summary(), k.uav_stats_all()):
            ctx.bus.subscribe_queue(key, self.q)
        self.start_slot = 0                           # the first slot this process runs
        self.gcs_beats = HeartbeatSchedule()         # the ground station's, on the wall clock
        self.last_housekeeping = -HOUSEKEEPING_PERIOD_S
        self.last_fleet_step = -FLEET_STEP_S
        self.in_mission = self.mission_over = False
        self.resumes = 0
        self.fleet_restore: dict = {}
        self.clock.attach(self)
        if self.resumed:
            self._restore()

    def run_identity(self) -> dict:
        """What a checkpoint must share with this run to be resumed by it."""
        sc = self.sc
        return {"scenario": sc.name, "scheme": sc.scheme.name, "seed": self.ctx.seed,
                "n_uav": self.w.n_uav, "n_ue": self.w.n_ue, "realtime": self.clock.realtime}

    # ---- the run --------------------------------------------------------------------------
    def run(self, slots: int) -> dict:
        """The mission: connect, fly (or rejoin), slots start_slot .. slots-1, the end."""
        if self.start_slot > slots:
            raise ProcessError(f"--resume: the checkpoint is at slot {self.start_slot - 1}, "
                               f"but the run has {slots} slots")
        finished = self.recorder.finished_metrics(slots) if self.resumed else None
        if finished is not None:          # killed after the run's end: its records are whole
            print("cc: --resume: the run had finished (metrics.json written); nothing to resume",
                  file=sys.stderr, flush=True)
            return finished
        try:
            self.commands.connect()
            if self.resumed:
                self.rejoin()
            else:
                self.clock.fly(self.sc.sil.flight_timeout_s)
                self.commands.report_flight(self.clock.wall(), final=True)
                self.setpoints.set_targets(self.clock.initial_targets(self.w.n_uav))
        except FleetError as err:
            raise ProcessError(str(err)) from None
        if self.gcs is None:              # a ground station watching keeps its streams
            self.commands.thin_telemetry()
        self.in_mission = True
        freeze_heap()                     # the flight phase's state: never scanned in a slot
        self.clock.start_mission(self.start_slot, self.resumed)
        self.fleet.start_mission(self.clock.mission_zero())
        try:
            for t in range(self.start_slot, slots):
                self.clock.begin_slot(t)
                self.run_slot(t)
                self.clock.end_slot(t)
                self.commit(t, final=t == slots - 1)
        finally:
            self.setpoints.stop()
        self.clock.end_mission()
        self.fleet.close_mission(self.clock.mission_zero() + slots * self.clock.slot_s)  # the run's end
        self.mission_over = True                        # no re-engagement from here on
        self.clock.tick(slots)                          # the last move, on u of the last slot
        self.end_mission()
        self.clock.tick(slots, final=True)              # counters, and the processes end
        self.clock.pump(self.sc.sil.lockstep_timeout_s, "the evaluator's summary",
                        lambda: self.inbox.eval_summary is not None)
        try:
            self.clock.pump(5.0, "", self.inbox.all_reported)
        except ProcessError:
            pass                                         # an external autopilot does not report
        return self.finish(slots)

    def run_slot(self, t: int) -> None:
        """Slot t: channel state, plan, requests, reports, close, command, record."""
        clock = self.clock
        clock.tick(t, resend=self.resumed and t == self.start_slot)   # errors the dead CC lost
        csi = self.inbox.csi
        clock.pump(self.sc.sil.lockstep_timeout_s, f"channel state of slot {t}", lambda: t in csi)
        c0 = clock.perf()
        sysids = {j: v.sysid for j, v in self.fleet.views.items()}
        requests = self.round.plan(t, csi.pop(t), clock.slot_ms(t), sysids)
        compute = clock.perf() - c0
        self.send_requests(requests)
        clock.collect_reports(t)
        csi.pop(t, None)                            # a replay's CSI (the same)
        c1 = clock.perf()
        command = self.round.close()
        self.tally.compute_ms.append((compute + clock.perf() - c1) * 1000)
        self.setpoints.set_targets(command.u)
        clock.after_close(t)
        self.recorder.record_slot(t, self.core, self.sc.positioning.mse_req_m2)

    def send_requests(self, req: SensingRequests) -> None:
        """Slot t's allocation to the radio and a sensing request to every scheduled payload."""
        self.ctx.bus.put(self.ctx.keys.link_alloc(), req.alloc.encode())
        with self.links.bundle():
            for uav, build in req.requests:
                self.links.send(uav, build, attachment=req.attachment)

    def commit(self, t: int, final: bool = False) -> None:
        """End of slot t: its records, then the checkpoint (see :mod:`cc.recorder`)."""
        now = self.clock.now()
        state = RunState(self.links.seq, self.clock.prelude_s, self.clock.flight_s, self.inbox.link_counts,
                         {str(j): v.mission_record(now) for j, v in self.fleet.views.items()},
                         self.resumes)
        self.recorder.commit(t, self.core, self.tally, state, self.tlog, self.clock.wall(), final)

    def end_mission(self) -> None:
        """No more acceleration targets; every vehicle left hovering in its hold mode."""
        self.setpoints.set_targets(None)
        self.commands.hold()

    def finish(self, slots: int) -> dict:
        """metrics.json and traces.npz (by the recorder); the telemetry log closed."""
        sil = sil_section(
            self.clock.mode, self.tally, self.resumes, self.clock.loop_s, self.clock.flight_s,
            self.fleet.summary(), self.inbox.link_counts,
            dict(self.gcs.counts) if self.gcs is not None else None, self.inbox.vehicle_stats,
            {**{f"frame_{k}": v for k, v in self.links.parse_errors().items() if v}, **self.round.rejected()})
        self.recorder.sync(self.tlog)
        m = self.recorder.finish(slots, self.core, self.ctx.seed, self.inbox.eval_summary.__dict__, sil)
        self.tlog.close()
        return m

    # ---- resume -----------------------------------------------------------------------------
    def _restore(self) -> None:
        """Take the checkpoint's state: the model, the tally, the counters and the clocks."""
        state = self.recorder.restore(self.core, self.tally)
        self.start_slot = self.core.slot + 1
        self.links.seq = state.seq
        self.clock.restore(state.prelude_s, state.flight_s, self.start_slot)
        self.inbox.link_counts, self.resumes = state.link_counts, state.resumes
        self.fleet_restore = state.fleet

    def rejoin(self) -> None:
        """Resume: the vehicles are flying the mission; take them back as ready, with their
        counters (the watch re-engages any that left the CC's mode while the CC was down)."""
        now = self.clock.now()
        for j in self.fleet.views:
            self.fleet.rejoin(j, self.fleet_restore.get(str(j), {}), now)
        self.clock.rejoin()

    # ---- what the clock drives (cc.clock.Paced) -------------------------------------------------
    def all_ready(self) -> bool:
        return self.fleet.all_ready()

    def waiting_for(self) -> str:
        return self.fleet.waiting_for()

    def slot_done(self, t: int) -> bool:
        return t in self.inbox.done_slots

    def replay_slot(self, t: int) -> None:
        self.send_requests(self.round.last)

    def close_reports(self) -> None:
        self.round.close_reports()

    def stream(self, time_ms: int) -> None:
        self.setpoints.stream(time_ms)

    def collect(self):
        """The datagrams sent to the vehicles in the block, handed back (a lockstep step)."""
        return self.links.collect()

    def start_streamer(self) -> None:
        self.setpoints.start()

    def targets_ready(self) -> None:
        self.setpoints.targets_ready()

    def step_fleet(self) -> None:
        self.commands.step()

    def refresh_views(self) -> None:
        self.commands.refresh()

    def poll_heartbeats(self) -> None:
        self.commands.poll_heartbeats()

    def handle(self, timeout: float) -> None:
        """Housekeeping, then one received sample (waiting at most ``timeout`` s for it)."""
        self.housekeeping()
        sample = next_sample(self.q, timeout)
        if sample is not None:
            self.inbox.dispatch(sample)

    # ---- what comes in ----------------------------------------------------------------------
    def from_gcs(self, msg: Message, target_system: int) -> int:
        """A ground station's message: to every vehicle with that system id (0: to all); how
        many it went to."""
        sent = 0
        with self.links.bundle():
            for j, view in self.fleet.views.items():
                if target_system in (0, view.sysid):
                    self.links.forward(j, msg)
                    sent += 1
        return sent

    def housekeeping(self) -> None:
        """The HEARTBEATs (:mod:`cc.heartbeats`) the setpoint rounds did not carry, the
        ground station's; the fleet's flight phase and watch."""
        wall = self.clock.wall()
        if wall - self.last_housekeeping < HOUSEKEEPING_PERIOD_S:
            return
        self.last_housekeeping = wall
        if self.clock.realtime:          # lockstep: every one rides a sim-time setpoint round
            self.setpoints.heartbeats()
        if self.gcs is not None and self.gcs_beats.take(0, int(wall * 1000)):
            self.gcs.heartbeat()
        if ((self.clock.fleet_on_wall_clock or self.in_mission) and not self.mission_over
                and wall - self.last_fleet_step >= FLEET_STEP_S):
            self.last_fleet_step = wall
            self.commands.step()
        if not self.in_mission:
            self.commands.report_flight(wall)

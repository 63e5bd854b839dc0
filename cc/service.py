"""The control-centre service: the slotted loop of Fig. 2 against MAVLink vehicles.

Per slot: advance the clock, read the channel state, predict and schedule (CcCore.plan),
publish the blocklength allocation, request sensing from the scheduled UAV_A, collect the
reports that arrive before the deadline, estimate / predict and command every UAV_A
(CcCore.close), stream the acceleration targets. It never reads the truth keys.
"""
from __future__ import annotations

import json
import queue
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scc.cc_core import CcCore
from scc.engine import alloc_traces
from scc.sil import mavlink_map as mm
from scc.sil.process import Context, ProcessError, loads, tick

from .tlog import TlogWriter


@dataclass
class SilCounters:
    """What only the SIL service counts (the model's counters are CcCore's tally)."""

    rejected: dict = field(default_factory=dict)
    compute_ms: list = field(default_factory=list)
    deadline_misses: int = 0

    def count(self, reason: str, n: int = 1) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + n


class ControlCentre:
    def __init__(self, ctx: Context, out: Path) -> None:
        self.ctx, self.out = ctx, out
        w, sc = ctx.world, ctx.scenario
        self.w, self.sc = w, sc
        self.core = CcCore(w)
        self.mav = mm.make_mav(mm.CC_SYSTEM_ID, mm.CC_COMPONENT_ID)
        self.parser = mm.FrameParser()
        self.texts = mm.StatusTextAssembler()
        self.assembler = mm.SensingAssembler(
            {j + 1: [int(b) + 1 for b in w.triples[j]] for j in range(w.n_uav)})
        self.tally = SilCounters()
        self.q: queue.Queue = queue.Queue()
        k = ctx.keys
        for key in (k.cc_rx(), k.link_csi(), k.link_slot_done(), ctx.eval_summary_key(),
                    f"{k.prefix}/uav/*/stats"):
            ctx.bus.subscribe_queue(key, self.q)
        out.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(out / "cc.tlog")
        self.heartbeats: dict[int, object] = {}
        self.acks: list = []
        self.reports: dict[int, mm.SensingReport] = {}
        self.targets = np.zeros((w.n_uav, 2))
        self.eval_summary: dict | None = None
        self.csi: dict[int, list] = {}
        self.done_slots: set[int] = set()
        self.link_counts: dict = {}
        self.vehicle_stats: dict[int, dict] = {}
        self.records = open(out / "slots.jsonl", "a", buffering=1)   # one complete line per slot

    # ---- transport ------------------------------------------------------------------------
    def send(self, j: int, frame: bytes) -> None:
        self.ctx.bus.put(self.ctx.keys.cc_tx(j), frame)
        self.tlog.write([frame])

    def pump(self, timeout: float, what: str, until) -> None:
        """Handle incoming messages until `until()` holds (or time out)."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProcessError(f"timed out after {timeout:.0f} s waiting for {what}")
            try:
                key, data = self.q.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            self.dispatch(key, data)

    def dispatch(self, key: str, data: bytes) -> None:
        k = self.ctx.keys
        if key == k.cc_rx():
            self.on_frames(data)
        elif key == k.link_csi():
            msg = loads(data, key)
            self.csi[msg["slot"]] = msg["gain"]
        elif key == k.link_slot_done():
            msg = loads(data, key)
            self.done_slots.add(msg["slot"])
            self.link_counts = msg.get("counts", {})
        elif key == self.ctx.eval_summary_key():
            self.eval_summary = loads(data, key)
        elif key.endswith("/stats"):
            self.vehicle_stats[int(key.split("/")[-2])] = loads(data, key)

    def on_frames(self, data: bytes) -> None:
        msgs = self.parser.feed(data)
        self.tlog.write([m.get_msgbuf() for m in msgs])
        for msg in msgs:
            src = msg.get_srcSystem()
            kind = msg.get_type()
            if msg.get_srcComponent() == mm.SENSING_COMPONENT_ID:
                rep = self.assembler.accept(msg)
                if rep is not None:
                    self.reports[rep.uav] = rep
            elif kind == "HEARTBEAT":
                self.heartbeats[src] = msg
            elif kind == "COMMAND_ACK":
                self.acks.append((src, msg.command, msg.result))
            elif kind == "STATUSTEXT":
                st = self.texts.accept(msg)
                if st is not None:
                    self.tally.count("statustext")
                    print(f"cc: UAV_A {src}: {st.text}", file=sys.stderr, flush=True)

    # ---- start-up -------------------------------------------------------------------------
    def start_vehicles(self) -> None:
        n = self.w.n_uav
        timeout = self.sc.sil.lockstep_timeout_s
        self.pump(timeout, "a HEARTBEAT from every UAV_A",
                  lambda: all(j in self.heartbeats for j in range(1, n + 1)))
        for j in range(1, n + 1):
            self.send(j, mm.encode_arm(self.mav, j, True))
            self.send(j, mm.encode_set_mode(self.mav, j, mm.MODE_OFFBOARD))
        self.pump(timeout, "COMMAND_ACK of arm and mode from every UAV_A",
                  lambda: len({(s, c) for s, c, r in self.acks if r == 0}) >= 2 * n)

    # ---- one slot -------------------------------------------------------------------------
    def run_slot(self, t: int, realtime: bool, t0: float) -> dict:
        sc, w = self.sc, self.w
        k, bus = self.ctx.keys, self.ctx.bus
        slot_ms = int(round(t * sc.dynamics.slot_s * 1000))
        bus.put_json(k.clock(), tick(t))
        self.pump(sc.sil.lockstep_timeout_s, f"channel state of slot {t}", lambda: t in self.csi)
        c0 = time.perf_counter()
        gain = np.asarray(self.csi.pop(t), dtype=float)
        na = w.n_uav
        plan = self.core.plan(t, gain)
        phi, theta = plan.phi.copy(), plan.theta
        compute = time.perf_counter() - c0
        links = [[j + 1, kk, float(theta[j, kk])] for j in range(na) if phi[j] for kk in range(3)]
        self.assembler.set_slot(slot_ms)
        self.reports = {}
        bus.put_json(k.link_alloc(), {"slot": t, "links": links})
        for j in np.flatnonzero(phi):
            self.send(int(j) + 1, mm.encode_request_sensing(self.mav, int(j) + 1, slot_ms))
        if realtime:
            deadline = t0 + (t + sc.sil.report_deadline_fraction) * sc.dynamics.slot_s
            try:
                self.pump(max(deadline - time.monotonic(), 0.0), "", lambda: t in self.done_slots)
            except ProcessError:
                pass                                     # the deadline: use what arrived
        else:
            self.pump(sc.sil.lockstep_timeout_s, f"the sensing reports of slot {t}",
                      lambda: t in self.done_slots)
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
        self.targets = u
        self.stream_targets(t)
        row = self.core.trace_row()
        exp_mse = row["exp_mse"]
        self.records.write(json.dumps({
            "slot": t, "scheduled": [int(j) + 1 for j in np.flatnonzero(phi)],
            "succeeded": [int(j) + 1 for j in np.flatnonzero(row["success"])],
            "symbols": float(row["symbols"].sum()), "max_expected_mse": float(exp_mse.max()),
            "failing_ues": [int(m) + 1 for m in np.flatnonzero(exp_mse > sc.positioning.mse_req_m2)],
            "u": u.tolist()}) + "\n")
        return row

    def stream_targets(self, t: int) -> None:
        slot_ms = int(round(t * self.sc.dynamics.slot_s * 1000))
        for j in range(self.w.n_uav):
            self.send(j + 1, mm.encode_accel_target(self.mav, j + 1, slot_ms,
                                                    float(self.targets[j, 0]),
                                                    float(self.targets[j, 1])))

    def hold_until(self, t_next: float, t: int) -> None:
        """Real time: stream the targets at command_rate_hz until the next slot starts."""
        period = 1.0 / self.sc.sil.command_rate_hz
        nxt = time.monotonic() + period
        while True:
            now = time.monotonic()
            if now >= t_next:
                return
            wait = min(nxt, t_next) - now
            try:
                key, data = self.q.get(timeout=max(wait, 0.0))
                self.dispatch(key, data)
            except queue.Empty:
                pass
            if time.monotonic() >= nxt and time.monotonic() < t_next:
                self.stream_targets(t)
                nxt += period

    # ---- the run --------------------------------------------------------------------------
    def run(self, slots: int, realtime: bool) -> dict:
        self.start_vehicles()
        rows = []
        t0 = time.monotonic()
        dt = self.sc.dynamics.slot_s
        for t in range(slots):
            if realtime:
                time.sleep(max(0.0, t0 + t * dt - time.monotonic()))
            rows.append(self.run_slot(t, realtime, t0))
            if realtime:
                # missed: the commands of slot t left after the slot was over
                if time.monotonic() > t0 + (t + 1) * dt:
                    self.tally.deadline_misses += 1
                self.hold_until(t0 + (t + 1) * dt, t)
        self.loop_s = time.monotonic() - t0
        self.ctx.bus.put_json(self.ctx.keys.clock(), tick(slots, final=True))
        self.pump(self.sc.sil.lockstep_timeout_s, "the evaluator's summary",
                  lambda: self.eval_summary is not None)
        try:
            self.pump(5.0, "", lambda: len(self.vehicle_stats) == self.w.n_uav)
        except ProcessError:
            pass                                         # an external autopilot may not report
        return self.finish(slots, rows, realtime)

    def finish(self, slots: int, rows: list[dict], realtime: bool) -> dict:
        ev, ty = self.eval_summary, self.tally
        m = self.core.metrics(slots, self.ctx.seed, errors=ev)
        cms = np.array(ty.compute_ms)
        m["sil"] = {"mode": "realtime" if realtime else "lockstep",
                    "cc_compute_ms_median": float(np.median(cms)) if cms.size else None,
                    "cc_compute_ms_p99": float(np.percentile(cms, 99)) if cms.size else None,
                    "deadline_misses": ty.deadline_misses,
                    "slot_loop_s": self.loop_s,
                    "link": self.link_counts,
                    "vehicles": {str(j): {k: v for k, v in c.items() if v}
                                 for j, c in sorted(self.vehicle_stats.items())},
                    "rejected": {**ty.rejected, **{f"frame_{k}": v for k, v in self.parser.counters.items() if v},
                                 **{f"report_{k}": v for k, v in self.assembler.rejected.items() if v}}}
        traces = alloc_traces(slots, self.w)
        for i, r in enumerate(rows):
            for key, v in r.items():
                traces[key][i] = v
        err_path = self.out / "ue_errors.npy"
        if err_path.exists():
            traces["ils_err"] = np.load(err_path)
        traces.pop("x")                                  # truth: not the CC's to know
        np.savez_compressed(self.out / "traces.npz", **traces)
        tmp = self.out / "metrics.json.tmp"
        tmp.write_text(json.dumps(m, indent=2) + "\n")
        tmp.replace(self.out / "metrics.json")
        self.tlog.close()
        self.records.close()
        return m

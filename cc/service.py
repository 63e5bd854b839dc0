"""The control-centre service: the slotted loop of Fig. 2 against MAVLink vehicles.

Per slot: advance the clock, read the channel state, predict and schedule (scc.slot.cc_plan),
publish the blocklength allocation, request sensing from the scheduled UAV_A, collect the
reports that arrive before the deadline, estimate / predict and command every UAV_A
(scc.slot.cc_close), stream the acceleration targets. It never reads the truth keys.
"""
from __future__ import annotations

import dataclasses
import json
import queue
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scc.engine import CcState, alloc_traces
from scc.metrics import Metrics, Totals
from scc.scheduling import NONE, SCHEME_CODES
from scc.sil import mavlink_map as mm
from scc.sil import protocol
from scc.sil.mavzenoh import MavZenoh
from scc.sil.process import Context, ProcessError
from scc.slot import cc_close, cc_plan

from .tlog import TlogWriter


@dataclass
class Tally:
    """Counters of the run, as the batch engine keeps them."""

    n_uav: int
    n_ue: int
    schedules: np.ndarray = None
    successes: np.ndarray = None
    symbols: np.ndarray = None
    failures: np.ndarray = None
    max_mse: float = 0.0
    cap_hits: int = 0
    rejected: dict = field(default_factory=dict)
    compute_ms: list = field(default_factory=list)
    deadline_misses: int = 0

    def __post_init__(self) -> None:
        self.schedules = np.zeros(self.n_uav, np.int64)
        self.successes = np.zeros(self.n_uav, np.int64)
        self.symbols = np.zeros(self.n_uav)
        self.failures = np.zeros(self.n_ue, np.int64)

    def count(self, reason: str, n: int = 1) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + n


class ControlCentre:
    def __init__(self, ctx: Context, out: Path) -> None:
        self.ctx, self.out = ctx, out
        w, sc = ctx.world, ctx.scenario
        self.w, self.sc = w, sc
        self.code = SCHEME_CODES[sc.scheme.name]
        self.a_pred = w.plant.a if self.code == NONE else w.plant.a_cl
        self.state = CcState.initial(w.n_uav)
        k = ctx.keys
        self.links = {j: MavZenoh(ctx.bus, k.cc_tx(j), source_system=mm.CC_SYSTEM_ID,
                                  source_component=mm.CC_COMPONENT_ID)
                      for j in range(1, w.n_uav + 1)}
        self.subs = protocol.subticks(sc.sil.command_rate_hz, sc.dynamics.slot_s)
        self.texts = mm.StatusTextAssembler()
        self.assembler = mm.SensingAssembler(
            {j + 1: [int(b) + 1 for b in w.triples[j]] for j in range(w.n_uav)})
        self.tally = Tally(w.n_uav, w.n_ue)
        self.q: queue.Queue = queue.Queue()
        for key in (k.cc_rx_all(), k.link_csi(), k.link_slot_done(), k.eval_errors(),
                    k.eval_summary(), k.uav_stats_all()):
            ctx.bus.subscribe_queue(key, self.q)
        out.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(out / "cc.tlog")
        self.heartbeats: dict[int, object] = {}
        self.acks: list = []
        self.reports: dict[int, mm.SensingReport] = {}
        self.targets = np.zeros((w.n_uav, 2))
        self.eval_summary: protocol.EvalSummary | None = None
        self.ue_errors: dict[int, np.ndarray] = {}
        self.csi: dict[int, list] = {}
        self.done_slots: set[int] = set()
        self.link_counts: dict = {}
        self.vehicle_stats: dict[int, dict] = {}
        self.records = open(out / "slots.jsonl", "a", buffering=1)   # one complete line per slot

    # ---- transport ------------------------------------------------------------------------
    def send(self, j: int, frame: bytes) -> None:
        self.links[j].write(frame)
        self.tlog.write([frame])

    def pump(self, timeout: float, what: str, until) -> None:
        """Handle incoming messages until `until()` holds (or time out)."""
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProcessError(f"timed out after {timeout:.0f} s waiting for {what}")
            try:
                sample = self.q.get(timeout=min(left, 0.5))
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
                self.link_counts = dict(done.counts)
            elif key == k.eval_errors():
                errs = protocol.UeErrors.decode(data, key, w.n_ue)
                self.ue_errors[errs.slot] = errs.errors
            elif key == k.eval_summary():
                self.eval_summary = protocol.EvalSummary.decode(data, key)
            elif key.endswith("/stats"):
                j = k.parse_uav_key(key)[0]
                self.vehicle_stats[j] = protocol.decode_counters(data, key)
            else:
                self.on_frames(k.parse_cc_rx_key(key), data)
        except ValueError as err:            # ProtocolError and bad keys
            self.tally.count("bad_input")
            print(f"cc: dropped {err}", file=sys.stderr, flush=True)

    def on_frames(self, j: int, data: bytes) -> None:
        link = self.links.get(j)
        if link is None:
            raise ValueError(f"no UAV_A {j}")
        msgs = link.messages(data)
        self.tlog.write([m.get_msgbuf() for m in msgs])
        for msg in msgs:
            kind = msg.get_type()
            if msg.get_srcComponent() == mm.SENSING_COMPONENT_ID:
                if kind == "COMMAND_ACK":
                    continue
                part = mm.decode_sensing_part(msg)
                if part is None:
                    continue
                rep = self.assembler.accept_part(dataclasses.replace(part, uav=j))
                if rep is not None:
                    self.reports[rep.uav] = rep
            elif kind == "HEARTBEAT":
                self.heartbeats[j] = msg
            elif kind == "COMMAND_ACK":
                self.acks.append((j, msg.command, msg.result))
            elif kind == "STATUSTEXT":
                st = self.texts.accept(msg)
                if st is not None:
                    self.tally.count("statustext")
                    print(f"cc: UAV_A {j}: {st.text}", file=sys.stderr, flush=True)

    # ---- start-up -------------------------------------------------------------------------
    def start_vehicles(self) -> None:
        n = self.w.n_uav
        timeout = self.sc.sil.lockstep_timeout_s
        self.pump(timeout, "a HEARTBEAT from every UAV_A",
                  lambda: all(j in self.heartbeats for j in range(1, n + 1)))
        for j in range(1, n + 1):
            mav, sysid = self.links[j].mav, self.heartbeats[j].get_srcSystem()
            self.send(j, mm.encode_arm(mav, sysid, True))
            self.send(j, mm.encode_set_mode(mav, sysid, mm.MODE_OFFBOARD))
        self.pump(timeout, "COMMAND_ACK of arm and mode from every UAV_A",
                  lambda: len({(s, c) for s, c, r in self.acks if r == 0}) >= 2 * n)

    # ---- one slot -------------------------------------------------------------------------
    def run_slot(self, t: int, realtime: bool, t0: float) -> dict:
        sc, w, st = self.sc, self.w, self.state
        k, bus = self.ctx.keys, self.ctx.bus
        slot_ms = int(round(t * sc.dynamics.slot_s * 1000))
        bus.put(k.clock(), protocol.Tick(t).encode())
        self.pump(sc.sil.lockstep_timeout_s, f"channel state of slot {t}", lambda: t in self.csi)
        c0 = time.perf_counter()
        gain = self.csi.pop(t)
        na, m = w.n_uav, w.n_ue
        phi = np.zeros(na, np.bool_)
        theta, ps = np.zeros((na, 3)), np.zeros((na, 3))
        cap_hit = np.zeros((na, 3), np.bool_)
        kap, p_cl, exp_mse = np.zeros(na), np.zeros(na), np.zeros(m)
        qc, qo = np.zeros((na, 2, 2)), np.zeros((na, 2, 2))
        cc_plan(self.code, t, sc.scheme.periodic_interval_slots, sc.scheme.scaling_factor**2,
                w.plant.a, self.a_pred, w.plant.q_w, w.f_cl, st.xbar, st.e, w.served_h,
                w.served_sigma2, w.served_count, w.triples, w.mean_snr, gain, w.q_inv,
                float(sc.radio.data_bits), float(sc.radio.max_blocklength_symbols), w.serving,
                w.ue_h, w.ue_s, w.ue_base, phi, theta, ps, cap_hit, kap, qc, qo, p_cl, exp_mse)
        compute = time.perf_counter() - c0
        links = [[j + 1, kk, float(theta[j, kk])] for j in range(na) if phi[j] for kk in range(3)]
        self.assembler.set_slot(slot_ms)
        self.reports = {}
        bus.put(k.link_alloc(), protocol.Alloc(t, tuple(map(tuple, links))).encode())
        for j in np.flatnonzero(phi):
            uav = int(j) + 1
            self.send(uav, mm.encode_request_sensing(self.links[uav].mav, self.sysid(uav), slot_ms,
                                                     target_component=mm.SENSING_COMPONENT_ID))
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
        xhat, u = np.zeros((na, 6)), np.zeros((na, 2))
        s, p = sc.sensing, w.plant
        cc_close(self.code, success, ranges, kin, w.beacons, w.triples, w.hps, s.ml_tolerance_m,
                 s.ml_max_iterations, p.k, p.accel_limit, p.a, self.a_pred, p.q_w, w.r_eta,
                 st.xbar, st.e, xhat, u)
        compute += time.perf_counter() - c1
        self.tally.compute_ms.append(compute * 1000)
        self.targets = u
        self.stream_targets(t)
        ty = self.tally
        ty.schedules += phi
        ty.successes += success
        ty.symbols += theta.sum(axis=1)
        ty.cap_hits += int(cap_hit.sum())
        ty.failures += exp_mse > sc.positioning.mse_req_m2
        ty.max_mse = max(ty.max_mse, float(exp_mse.max()))
        self.records.write(json.dumps({
            "slot": t, "scheduled": [int(j) + 1 for j in np.flatnonzero(phi)],
            "succeeded": [int(j) + 1 for j in np.flatnonzero(success)],
            "symbols": float(theta.sum()), "max_expected_mse": float(exp_mse.max()),
            "failing_ues": [int(m) + 1 for m in np.flatnonzero(exp_mse > sc.positioning.mse_req_m2)],
            "u": u.tolist()}) + "\n")
        return {"phi": phi, "success": success, "blocked": np.array(
                    [w.blocked(j, t) for j in range(na)]),
                "symbols": theta.sum(axis=1), "kappa": kap, "gamma": w.mean_snr * gain,
                "u": u.copy(), "qc_diag": np.diagonal(qc, axis1=1, axis2=2).copy(),
                "qo_diag": np.diagonal(qo, axis1=1, axis2=2).copy(), "exp_mse": exp_mse}

    def sysid(self, uav: int) -> int:
        """The MAVLink system id of the vehicle on link ``uav`` (from its HEARTBEAT)."""
        return self.heartbeats[uav].get_srcSystem()

    def stream_targets(self, t: int, sub: int = 0) -> None:
        time_ms = int(round((t + sub / self.subs) * self.sc.dynamics.slot_s * 1000))
        for j in range(self.w.n_uav):
            uav = j + 1
            self.send(uav, mm.encode_accel_target(self.links[uav].mav, self.sysid(uav), time_ms,
                                                  float(self.targets[j, 0]),
                                                  float(self.targets[j, 1])))

    def substeps(self, t: int) -> None:
        """Lockstep: the rest of slot t in sim time, one tick and one setpoint per sub-slot, so
        that setpoints stream at command_rate_hz in sim time as a real autopilot needs."""
        for sub in range(1, self.subs):
            self.ctx.bus.put(self.ctx.keys.clock(), protocol.Tick(t, sub).encode())
            self.stream_targets(t, sub)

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
                self.dispatch(self.q.get(timeout=max(wait, 0.0)))
            except queue.Empty:
                pass
            if time.monotonic() >= nxt and time.monotonic() < t_next:
                self.stream_targets(t)
                nxt += period

    def frame_errors(self) -> dict[str, int]:
        """Parse errors summed over every vehicle link."""
        out: dict[str, int] = {}
        for link in self.links.values():
            for name, n in link.counters.items():
                out[name] = out.get(name, 0) + n
        return out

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
            if not realtime:
                self.substeps(t)
            else:
                # missed: the commands of slot t left after the slot was over
                if time.monotonic() > t0 + (t + 1) * dt:
                    self.tally.deadline_misses += 1
                self.hold_until(t0 + (t + 1) * dt, t)
        self.loop_s = time.monotonic() - t0
        self.ctx.bus.put(self.ctx.keys.clock(), protocol.Tick(slots, final=True).encode())
        self.pump(self.sc.sil.lockstep_timeout_s, "the evaluator's summary",
                  lambda: self.eval_summary is not None)
        try:
            self.pump(5.0, "", lambda: len(self.vehicle_stats) == self.w.n_uav)
        except ProcessError:
            pass                                         # an external autopilot may not report
        return self.finish(slots, rows, realtime)

    def finish(self, slots: int, rows: list[dict], realtime: bool) -> dict:
        ev, ty = self.eval_summary, self.tally
        totals = Totals(slots=slots, slot_s=self.sc.dynamics.slot_s, schedules=ty.schedules,
                        successes=ty.successes, symbols=ty.symbols, failures_per_ue=ty.failures,
                        max_expected_mse=ty.max_mse, max_position_error=ev.max_position_error,
                        cap_hits=ty.cap_hits, sum_err2=ev.sum_err2, err_count=ev.err_count)
        m = Metrics.from_totals(totals, scheme=self.sc.scheme.name, seed=self.ctx.seed,
                                scenario=self.sc.name).data
        cms = np.array(ty.compute_ms)
        m["sil"] = {"mode": "realtime" if realtime else "lockstep",
                    "cc_compute_ms_median": float(np.median(cms)) if cms.size else None,
                    "cc_compute_ms_p99": float(np.percentile(cms, 99)) if cms.size else None,
                    "deadline_misses": ty.deadline_misses,
                    "slot_loop_s": self.loop_s,
                    "link": self.link_counts,
                    "vehicles": {str(j): {k: v for k, v in c.items() if v}
                                 for j, c in sorted(self.vehicle_stats.items())},
                    "rejected": {**ty.rejected, **{f"frame_{k}": v for k, v in self.frame_errors().items() if v},
                                 **{f"report_{k}": v for k, v in self.assembler.rejected.items() if v}}}
        traces = alloc_traces(slots, self.w)
        for i, r in enumerate(rows):
            for key, v in r.items():
                traces[key][i] = v
        for slot, errs in self.ue_errors.items():
            if 0 <= slot < slots:
                traces["ils_err"][slot] = errs
        traces.pop("x")                                  # truth: not the CC's to know
        np.savez_compressed(self.out / "traces.npz", **traces)
        tmp = self.out / "metrics.json.tmp"
        tmp.write_text(json.dumps(m, indent=2) + "\n")
        tmp.replace(self.out / "metrics.json")
        self.tlog.close()
        self.records.close()
        return m

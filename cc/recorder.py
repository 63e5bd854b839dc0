"""The CC's run record: what a run leaves in its ``--out`` folder, and what a resume reads back.

``slots.jsonl`` (one line per slot), ``cc.rows`` (the slot's trace row), ``cc.ue_errors`` (the
evaluator's per-UE errors) and the checkpoint, all written as the run goes (see
:mod:`cc.checkpoint` for the durability rules); at the end ``metrics.json`` (the model's
metrics, with the evaluator's truth-based errors merged in here, and the SIL's own figures
under ``sil``) and ``traces.npz`` (the rows, with the evaluator's ``ils_err`` and ``pos_err``;
no state truth).

The trace fields come from the run record's one table (:mod:`scc.trace`), the row itself from
CcCore.trace_row in :meth:`Recorder.record_slot`: nothing in ``cc/`` spells the fields.
"""
from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from typing import Protocol
from pathlib import Path

import numpy as np

from scc import atomic
from scc.cc_core import CcCore
from scc import trace
from scc.node import ProcessError

from . import checkpoint
from .checkpoint import CheckpointError, RecordFile, RowLayout
from .counters import SilCounters

def row_layout(world) -> RowLayout:
    """The layout of a CC trace row (:data:`scc.trace.CC_ROW`) for ``world``."""
    return RowLayout(trace.row_layout(world))


SYNC_PERIOD_S = 1.0
"""The records and the checkpoint are written every slot but fsynced at most this often (wall
time) and at the end: a crash of the CC loses nothing (the page cache outlives the process), a
crash of the machine at most the last SYNC_PERIOD_S of slots (docs/reliability.md)."""


class LogFile(Protocol):
    """The telemetry log as the recorder makes it durable (:class:`cc.tlog.TlogWriter`)."""

    def flush(self) -> None: ...
    def sync(self) -> None: ...


@dataclass
class RunState:
    """What a checkpoint keeps besides the model and the records (see :meth:`Recorder.commit`)."""

    seq: int
    prelude_s: float
    flight_s: float
    link_counts: dict
    fleet: dict
    resumes: int


class Recorder:
    """The records of one CC run in ``out``: afresh, or (``resume``) cut to the checkpoint."""

    def __init__(self, out: Path, world, identity: dict, resume: bool) -> None:
        self.out, self.world, self.identity = out, world, identity
        out.mkdir(parents=True, exist_ok=True)
        self.layout = row_layout(world)
        self.resumed = resume and checkpoint.find(out) is not None
        self.ue_errors: dict[int, np.ndarray] = {}
        self._row: dict | None = None
        self._checkpoint: tuple[dict, dict] | None = None
        self._synced_at = -SYNC_PERIOD_S           # wall time of the last fsync of the records
        if self.resumed:
            self._reopen()
        else:
            self.records = open(out / "slots.jsonl", "wb", buffering=0)   # one line per slot
            self.row_file = RecordFile(out / checkpoint.ROWS, self.layout.width)
            self.error_file = RecordFile(out / checkpoint.UE_ERRORS, 1 + world.n_ue + world.n_uav)

    def _reopen(self) -> None:
        out = self.out
        path = checkpoint.find(out)
        try:
            arrays, meta = checkpoint.read(path)
            checkpoint.check_matches(meta, self.identity, path)
            self.row_file = RecordFile(out / checkpoint.ROWS, self.layout.width, keep=meta["rows"])
            self.error_file = RecordFile(out / checkpoint.UE_ERRORS,
                                         1 + self.world.n_ue + self.world.n_uav,
                                         keep=meta["ue_errors"], whole=True)
            self.records = open(out / "slots.jsonl", "r+b", buffering=0)
        except (CheckpointError, OSError) as err:
            raise ProcessError(f"--resume: {err}") from None
        self.records.truncate(meta["jsonl_bytes"])
        self.records.seek(0, os.SEEK_END)
        for rec in self.error_file.read():
            self.ue_errors[int(rec[0])] = rec[1:]        # M UE errors, then N_A position errors
        self._checkpoint = (arrays, meta)

    # ---- as the run goes --------------------------------------------------------------------
    def on_ue_errors(self, slot: int, errors: np.ndarray, positions: np.ndarray) -> None:
        """The evaluator's errors of slot ``slot``: the UEs' ILS errors and the UAV_A's true
        position errors (kept for ``traces.npz``)."""
        row = np.concatenate([errors, positions])
        self.ue_errors[slot] = row
        self.error_file.append(np.concatenate([[slot], row]))

    def record_slot(self, t: int, core: CcCore, mse_req: float) -> None:
        """Slot t's line of ``slots.jsonl`` (its trace row goes to ``cc.rows`` on commit)."""
        row = self._row = core.trace_row()
        line = trace.slot_summary(t, row, mse_req)
        self.records.write(json.dumps(line).encode() + b"\n")

    def commit(self, t: int, core: CcCore, tally: SilCounters, state: RunState, log: LogFile,
               wall: float, final: bool = False) -> None:
        """End of slot t: its records written, then the checkpoint replaced atomically: what a
        killed CC resumes from (the page cache outlives the process). Durable against a crash
        of the machine (fsync, the telemetry ``log`` too) every :data:`SYNC_PERIOD_S` of
        ``wall`` time and at the ``final`` slot."""
        self.row_file.append(self.layout.flatten(self._row))
        durable = final or wall - self._synced_at >= SYNC_PERIOD_S
        if durable:
            self._synced_at = wall
            self.sync(log)
        else:
            log.flush()
        ty = core.tally
        meta = {**self.identity, "slot": t, "jsonl_bytes": self.records.tell(),
                "rows": self.row_file.count, "ue_errors": self.error_file.count,
                "seq": state.seq, "prelude_s": state.prelude_s, "flight_s": state.flight_s,
                "rejected": tally.rejected, "deadline_misses": tally.deadline_misses,
                "link_counts": state.link_counts, "fleet": state.fleet, "resumes": state.resumes}
        arrays = {"xbar": core.state.xbar, "e": core.state.e, "compute_ms": np.array(tally.compute_ms),
                  **{f"tally_{name}": getattr(ty, name) for name in ty._fields}}
        checkpoint.write(self.out / checkpoint.CHECKPOINT, arrays, meta, durable=durable)

    def sync(self, log: LogFile) -> None:
        """slots.jsonl, the rows, the UE errors and the telemetry log on disk (fsync)."""
        for f in (self.records, self.row_file, self.error_file):
            os.fsync(f.fileno())
        log.sync()

    def restore(self, core: CcCore, tally: SilCounters) -> RunState:
        """Resume: the checkpoint's model, tally and counters into ``core`` and ``tally``; the
        rest of its state returned (``resumes`` already counts this one)."""
        arrays, meta = self._checkpoint
        ty = core.tally
        core.state.xbar[:] = arrays["xbar"]
        core.state.e[:] = arrays["e"]
        for name in ty._fields:
            getattr(ty, name)[:] = arrays[f"tally_{name}"]
        core.slot = int(meta["slot"])
        tally.rejected = dict(meta["rejected"])
        tally.deadline_misses = int(meta["deadline_misses"])
        tally.compute_ms = [float(v) for v in arrays["compute_ms"]]
        print(f"cc: resumed after slot {core.slot} ({self.row_file.count} slots on record)",
              file=sys.stderr, flush=True)
        return RunState(int(meta["seq"]), float(meta["prelude_s"]), float(meta["flight_s"]),
                        dict(meta["link_counts"]), meta["fleet"], int(meta["resumes"]) + 1)

    def finished_metrics(self, slots: int) -> dict | None:
        """Resume: the metrics of a run whose every slot is on record and whose metrics.json
        was written (the CC was killed after its end, while the other processes ended); None
        when there is a slot left to run or the run's end to write."""
        _, meta = self._checkpoint
        path = self.out / "metrics.json"
        if int(meta["slot"]) + 1 < slots or not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            return None

    # ---- the end ------------------------------------------------------------------------------
    def finish(self, slots: int, core: CcCore, seed: int, eval_errors: dict, sil: dict) -> dict:
        """``metrics.json`` (with the evaluator's truth-based ``eval_errors`` and ``sil``) and
        ``traces.npz``; the records closed. Returns the metrics."""
        m = core.metrics(slots, seed, errors=eval_errors)
        m["sil"] = sil
        traces = trace.allocate(slots, self.world, trace.RUN_RECORD)   # truth: not the CC's
        for i, flat in enumerate(self.row_file.read()):
            for key, v in self.layout.unflatten(flat).items():
                traces[key][i] = v
        n_ue = self.world.n_ue
        for slot, row in self.ue_errors.items():
            if 0 <= slot < slots:
                traces["ils_err"][slot] = row[:n_ue]
                traces["pos_err"][slot] = row[n_ue:]
        np.savez_compressed(self.out / "traces.npz", **traces)
        atomic.write_text(self.out / "metrics.json", json.dumps(m, indent=2) + "\n")
        self.close()
        return m

    def close(self) -> None:
        for f in (self.records, self.row_file, self.error_file):
            f.close()


def median_p99(values: list) -> dict:
    """Median and 99th percentile of per-slot figures (None without any). ``reports_in_ms``:
    when a slot's last report part was in (ms after the slot started), over the ``in_time``
    slots where that happened before the report deadline, of ``slots``. ``u_ready_ms``: when the
    slot's u was computed and handed to the streamer (after the slot's length: a missed
    deadline)."""
    a = np.array(values, dtype=float)
    return {"median": float(np.median(a)) if a.size else None,
            "p99": float(np.percentile(a, 99)) if a.size else None}


def sil_section(mode: str, tally: SilCounters, resumes: int, loop_s: float, flight_s: float,
                fleet: dict, link: dict, gcs: dict | None, vehicles: dict, rejected: dict) -> dict:
    """The ``sil`` part of ``metrics.json``: the SIL's own figures."""
    realtime = mode == "realtime"
    compute = median_p99(tally.compute_ms)
    return {"mode": mode,
            "cc_compute_ms_median": compute["median"], "cc_compute_ms_p99": compute["p99"],
            "reports_in_ms": ({**median_p99(tally.reports_ms), "in_time": len(tally.reports_ms),
                               "slots": len(tally.compute_ms)} if realtime else None),
            "u_ready_ms": ({**median_p99(tally.u_ready_ms), "max": max(tally.u_ready_ms, default=None)}
                           if realtime else None),
            "deadline_misses": tally.deadline_misses,
            "resumes": resumes,
            "slot_loop_s": loop_s,
            "flight_phase_s": round(flight_s, 3),
            "fleet": fleet,
            "link": link,
            "gcs": gcs,
            "vehicles": {str(j): {k: v for k, v in c.items() if v} for j, c in sorted(vehicles.items())},
            "rejected": {**tally.rejected, **rejected}}

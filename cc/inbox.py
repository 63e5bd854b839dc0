"""What reaches the CC on the bus, routed: the radio's channel state and slot ends, the
evaluator's errors and summary, the vehicles' counters, and the vehicles' MAVLink frames
(report parts to the slot round, the rest to the fleet, the ground station and the log).

A malformed sample is dropped and counted (``bad_input``), never raised.
"""
from __future__ import annotations

import sys
from collections.abc import Callable

import numpy as np

from scc.mavlink.statustext import StatusTextAssembler
from scc.bus import protocol
from scc.bus.keys import Keys

from .counters import SilCounters
from .fleet import Fleet
from .gcs import GcsOutput
from .links import VehicleLinks
from .recorder import Recorder
from .slot_round import SlotRound


class Inbox:
    """The CC's view of the other processes, kept up to date by :meth:`dispatch`."""

    def __init__(self, world, keys: Keys, links: VehicleLinks, round_: SlotRound, fleet: Fleet,
                 recorder: Recorder, tally: SilCounters, gcs: GcsOutput | None,
                 wall: Callable[[], float]) -> None:
        self.w, self.keys, self.links, self.round, self.fleet = world, keys, links, round_, fleet
        self.recorder, self.tally, self.gcs, self.wall = recorder, tally, gcs, wall
        self.texts = StatusTextAssembler()
        self.csi: dict[int, np.ndarray] = {}
        self.done_slots: set[int] = set()
        self.link_counts: dict = {}
        self.link_final = False                       # link_counts are the radio's last word
        self.eval_summary: protocol.EvalSummary | None = None
        self.vehicle_stats: dict[int, dict] = {}

    def dispatch(self, sample) -> None:
        """Route one received sample."""
        k, w = self.keys, self.w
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
                errs = protocol.UeErrors.decode(data, key, w.n_ue, w.n_uav)
                self.recorder.on_ue_errors(errs.slot, errs.errors, errs.positions)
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
        """Frames from UAV_A j's link: report parts to the slot round, the rest to the fleet,
        then to the ground station: a GCS that answers a vehicle's first HEARTBEAT at once is
        routed by the system id the fleet has just learnt from it (forwarded first, the answer
        could reach :meth:`cc.service.ControlCentre.from_gcs` before it, and went nowhere)."""
        for msg in msgs:
            if self.round.accept(j, msg):
                continue
            self.fleet.on_message(j, msg, self.wall())
            if self.gcs is not None:
                self.gcs.forward(msg)
            if msg.get_type() == "STATUSTEXT":
                st = self.texts.accept(msg)
                if st is not None:
                    self.tally.count("statustext")
                    print(f"cc: UAV_A {j}: {st.text}", file=sys.stderr, flush=True)

    def all_reported(self) -> bool:
        """Every vehicle's counters and the radio's last ones are in."""
        return len(self.vehicle_stats) == self.w.n_uav and self.link_final

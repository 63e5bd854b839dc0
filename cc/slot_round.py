"""One slot of the CC's loop as frames in and frames out: no bus, no clock.

The round of slot t (Fig. 2 of "QoS-Oriented Sensing-Communication-Control Co-Design for
UAV-Enabled Positioning", Wang, Liu, Liu, Han):

1. :meth:`SlotRound.plan` - predict and schedule from the channel gains (CcCore.plan: the
   scheduling phi and the blocklength allocation theta, problem (P1)); gives the
   :class:`SensingRequests`: the allocation for the radio and one MAVLink sensing request for
   the ranging payload of every scheduled UAV_A.
2. :meth:`SlotRound.accept` - the reports as they arrive, part by part (three ranges, the
   velocity and the acceleration of eq. 4-9), assembled per UAV_A *by the link they came on*
   (several vehicles may share a system id); a part is counted once, a part of an older slot
   (or of this slot after :meth:`SlotRound.close_reports`, the report deadline) is late.
3. :meth:`SlotRound.close` - estimate, predict and command (CcCore.close: eq. 11-14): a UAV_A
   succeeds only with its complete report, and only if it was scheduled.
4. :func:`accel_target` - the frame that commands the acceleration target u of eq. (11).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from scc.cc_core import CcCore
from scc.mavlink.commands import send_request_sensing
from scc.mavlink.ids import SENSING_COMPONENT_ID, Message
from scc.mavlink.ranging import SensingAssembler, SensingReport, decode_sensing_part
from scc.mavlink.setpoints import send_accel_target
from scc.bus import protocol

from .counters import SilCounters
from .links import FrameBuilder


@dataclass(frozen=True)
class SensingRequests:
    """What slot t sends: the allocation (to the radio) and the payloads' sensing requests."""

    slot: int
    alloc: protocol.Alloc
    requests: tuple[tuple[int, FrameBuilder], ...]     # (UAV_A, its request's frames)
    attachment: bytes                                   # the radio knows a lost request

    @property
    def scheduled(self) -> list[int]:
        return [uav for uav, _ in self.requests]


@dataclass(frozen=True)
class SlotCommand:
    """Slot t's outcome: u (eq. 11) of every UAV_A, and which of them succeeded."""

    slot: int
    u: np.ndarray            # (n_uav, 2)
    success: np.ndarray      # (n_uav,) bool


def accel_target(sysid: int, time_ms: int, ax: float, ay: float) -> FrameBuilder:
    """The acceleration target (ax, ay) for the autopilot of system ``sysid``."""
    return lambda mav: send_accel_target(mav, sysid, time_ms, ax, ay)


def sensing_request(sysid: int, slot_ms: int) -> FrameBuilder:
    """The sensing request of slot ``slot_ms`` to the ranging payload of system ``sysid``."""
    return lambda mav: send_request_sensing(mav, sysid, slot_ms,
                                            target_component=SENSING_COMPONENT_ID)


class SlotRound:
    """The slot round over CcCore; :attr:`assembler` keeps the report parts across slots."""

    def __init__(self, core: CcCore, tally: SilCounters) -> None:
        self.core, self.tally = core, tally
        w = core.world
        self.triples = {j + 1: [int(b) + 1 for b in w.triples[j]] for j in range(w.n_uav)}
        self.assembler = SensingAssembler(self.triples)
        self.reports: dict[int, SensingReport] = {}
        self.phi = np.zeros(w.n_uav, np.bool_)
        self.last: SensingRequests | None = None

    def plan(self, t: int, gain: np.ndarray, slot_ms: int, sysids: Mapping[int, int]) -> SensingRequests:
        """Slot t's schedule from its channel gains; the requests to send (``sysids``: the
        system id of each UAV_A's vehicle)."""
        plan = self.core.plan(t, np.asarray(gain, dtype=float))
        phi, theta = plan.phi.copy(), plan.theta
        links = tuple((j + 1, k, float(theta[j, k])) for j in range(len(phi)) if phi[j] for k in range(3))
        self.phi = phi
        self.assembler.set_slot(slot_ms)
        self.reports = {}
        requests = tuple((int(j) + 1, sensing_request(sysids[int(j) + 1], slot_ms))
                         for j in np.flatnonzero(phi))
        self.last = SensingRequests(t, protocol.Alloc(t, links), requests, protocol.slot_attachment(t))
        return self.last

    def accept(self, uav: int, msg: Message) -> bool:
        """A message that came on UAV_A ``uav``'s link: True if it was a sensing-report part
        (taken, or rejected and counted by the assembler), False if it is something else."""
        if msg.get_srcComponent() != SENSING_COMPONENT_ID:
            return False
        part = decode_sensing_part(msg)
        if part is not None:
            rep = self.assembler.accept_part(replace(part, uav=uav))
            if rep is not None:
                self.reports[rep.uav] = rep
        return True

    def close_reports(self) -> None:
        """The report deadline has passed: parts of this slot from now on are late."""
        self.assembler.close()

    def close(self) -> SlotCommand:
        """Estimate, predict and command from the complete reports of the scheduled UAV_A."""
        w, phi = self.core.world, self.phi
        na = w.n_uav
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
        closed = self.core.close(success, ranges, kin)
        return SlotCommand(self.core.slot, closed.u.copy(), closed.success.copy())

    def rejected(self) -> dict[str, int]:
        """The report parts rejected so far, by reason (``report_*`` in metrics.json)."""
        a = self.assembler
        return {**{f"report_{k}": v for k, v in a.rejected.items() if v},
                **({"report_parts_late": a.late_parts} if a.late_parts else {})}

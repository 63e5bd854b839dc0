"""What every part of the autopilot shares: who it is (flavour, ids, its one pymavlink
``MAVLink`` object, which sends into the node's outbox), its parameters and telemetry encoder,
the vehicle state it last observed, its reject counters and its STATUSTEXT voice (rate-limited).

Every part sends with ``core.mav.<message>_send(...)`` (or a sender of :mod:`scc.mavlink`);
the frames wait in the outbox of the autopilot's :class:`~scc.mavlink.node.Node`, in packing
order, until the autopilot takes them at the end of its ``handle`` / ``poll``."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours import Flavour
from scc.mavlink.ids import Mav
from scc.mavlink.receive import PARSE_ERRORS
from scc.mavlink.statustext import StatusTextLimiter, send_statustext

from .params import ParamTable
from .telemetry import TelemetryEncoder, VehicleState

M = mavlink2

#: Everything the autopilot drops or refuses, by reason (parser errors first, counted by it).
REJECT_REASONS = (
    *PARSE_ERRORS,
    "wrong_sysid", "other_component", "unhandled_message",
    "unsupported_command", "unsupported_request", "unsupported_stream", "bad_param",
    "unknown_mode", "mode_refused", "arm_refused", "disarm_refused", "takeoff_refused",
    "unsupported_frame", "unsupported_type_mask", "non_finite", "over_limit", "denied_mode",
    "param_unknown", "param_refused", "ftp_unsupported", "failsafe", "statustext_suppressed",
    "mission_refused", "mission_timeout", "signing_refused",
)

#: A command's (MAV_RESULT, what to send after the COMMAND_ACK): it sends after the ACK is
#: packed, so that the wire order is the sequence-number order.
Result = tuple[int, Callable[[], None] | None]


def _grounded() -> VehicleState:
    return VehicleState(np.zeros(6), 0.0, 0.0, M.MAV_LANDED_STATE_ON_GROUND)


@dataclass
class Component:
    """The autopilot component (sysid, 1): shared by its command, mode, setpoint, parameter
    and message parts."""

    flavour: Flavour
    sysid: int
    mav: Mav
    params: ParamTable
    telemetry: TelemetryEncoder
    statustext: StatusTextLimiter = field(default_factory=StatusTextLimiter)
    state: VehicleState = field(default_factory=_grounded)
    counts: dict[str, int] = field(
        default_factory=lambda: {r: 0 for r in REJECT_REASONS if r not in PARSE_ERRORS})

    def count(self, reason: str) -> None:
        """One more rejection of kind ``reason`` (one of :data:`REJECT_REASONS`)."""
        self.counts[reason] += 1

    def text(self, severity: int, text: str, key: str, wall_s: float) -> None:
        """Send a STATUSTEXT, unless the same ``key`` was said too recently (then counted)."""
        if not self.statustext.allow(key, wall_s):
            self.count("statustext_suppressed")
            return
        send_statustext(self.mav, severity, text)

    @property
    def on_ground(self) -> bool:
        return self.state.landed_state == M.MAV_LANDED_STATE_ON_GROUND

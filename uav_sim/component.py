"""What every part of the autopilot shares: who it is (flavour, ids, its one packer), its
parameters and telemetry encoder, the vehicle state it last observed, its reject counters, its
STATUSTEXT voice (rate-limited) and the frames queued to go out at the next call."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.flavours import Flavour
from scc.sil import mavlink_map as mm

from .params import ParamTable
from .statustext import StatusTextLimiter
from .telemetry import TelemetryEncoder, VehicleState

M = mavlink2

#: Everything the autopilot drops or refuses, by reason (parser errors first, counted by it).
REJECT_REASONS = (
    *mm.PARSER_ERRORS,
    "wrong_sysid", "other_component", "unhandled_message",
    "unsupported_command", "unsupported_request", "unsupported_stream", "bad_param",
    "unknown_mode", "mode_refused", "arm_refused", "disarm_refused", "takeoff_refused",
    "unsupported_frame", "unsupported_type_mask", "non_finite", "over_limit", "denied_mode",
    "param_unknown", "param_refused", "ftp_unsupported", "failsafe", "statustext_suppressed",
)

#: A command's (MAV_RESULT, what to send after the COMMAND_ACK): frames are built after the ACK
#: is packed, so that the wire order is the sequence-number order.
Result = tuple[int, Callable[[], list[bytes]] | None]


def _grounded() -> VehicleState:
    return VehicleState(np.zeros(6), 0.0, 0.0, M.MAV_LANDED_STATE_ON_GROUND)


@dataclass
class Component:
    """The autopilot component (sysid, 1): shared by its command, mode, setpoint, parameter
    and message parts."""

    flavour: Flavour
    sysid: int
    mav: mm.Mav
    params: ParamTable
    telemetry: TelemetryEncoder
    statustext: StatusTextLimiter = field(default_factory=StatusTextLimiter)
    state: VehicleState = field(default_factory=_grounded)
    counts: dict[str, int] = field(
        default_factory=lambda: {r: 0 for r in REJECT_REASONS if r not in mm.PARSER_ERRORS})
    outbox: list[bytes] = field(default_factory=list)

    def count(self, reason: str) -> None:
        """One more rejection of kind ``reason`` (one of :data:`REJECT_REASONS`)."""
        self.counts[reason] += 1

    def text(self, severity: int, text: str, key: str, wall_s: float) -> list[bytes]:
        """A STATUSTEXT, unless the same ``key`` was said too recently (then counted)."""
        if not self.statustext.allow(key, wall_s):
            self.count("statustext_suppressed")
            return []
        return [mm.encode_statustext(self.mav, severity, text)]

    def take_outbox(self) -> list[bytes]:
        """The queued frames (emptied)."""
        frames, self.outbox = self.outbox, []
        return frames

    @property
    def on_ground(self) -> bool:
        return self.state.landed_state == M.MAV_LANDED_STATE_ON_GROUND

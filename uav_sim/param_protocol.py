"""The MAVLink parameter protocol over the autopilot's :class:`~uav_sim.params.ParamTable`:
PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE (see :mod:`uav_sim.params`),
sent into the autopilot's outbox."""
from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.ids import Message

from .component import Component

M = mavlink2


def param_name(raw) -> str:
    """A param_id field as text (up to its first NUL)."""
    name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return name.split("\0", 1)[0]


class ParamProtocol:
    """Answers the parameter messages; ``changed(now, wall)`` runs after every PARAM_SET."""

    def __init__(self, core: Component, changed: Callable[[float, float], None]) -> None:
        self.core, self.changed = core, changed

    def _send_value(self, index: int) -> None:
        """PARAM_VALUE of parameter ``index``."""
        params = self.core.params
        name, value, ptype = params.encode(index)
        self.core.mav.param_value_send(name.encode("ascii"), value, ptype, len(params), index)

    def on_request_list(self, msg: Message, now: float, wall: float) -> None:
        for i in range(len(self.core.params)):
            self._send_value(i)

    def on_request_read(self, msg: Message, now: float, wall: float) -> None:
        params, index = self.core.params, msg.param_index
        if index < 0:
            index = params.index_of(param_name(msg.param_id))
        if index is None or not 0 <= index < len(params):
            self.core.count("param_unknown")
            return
        self._send_value(index)

    def on_set(self, msg: Message, now: float, wall: float) -> None:
        """PARAM_SET -> PARAM_VALUE (the value now held), then the STATUSTEXT if refused."""
        core, params = self.core, self.core.params
        index = params.index_of(param_name(msg.param_id))
        if index is None:
            core.count("param_unknown")
            return
        value = params.decode(index, msg.param_value, msg.param_type)
        why = None if value is None else params.set(index, value)
        self.changed(now, wall)
        self._send_value(index)
        if value is None or why is not None:
            core.count("param_refused")
            core.text(M.MAV_SEVERITY_WARNING, f"Param set refused: {why}", "param", wall)

"""What the autopilot sends unasked and on request: HEARTBEAT at 1 Hz, the telemetry streams
(their SRx parameters, REQUEST_DATA_STREAM, MAV_CMD_SET_MESSAGE_INTERVAL /
GET_MESSAGE_INTERVAL) and single messages (MAV_CMD_REQUEST_MESSAGE and the older request
commands), all sent into the autopilot's outbox. https://mavlink.io/en/services/telemetry.html"""
from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.fields import param_to_int
from scc.mavlink.ids import Message

from .component import Component, Result
from .telemetry import GROUP_OF_STREAM, HEARTBEAT_S, StreamSchedule, group_messages

M = mavlink2


class MessageScheduler:
    """The HEARTBEAT clock, the stream schedule and message requests of one autopilot.

    Args:
        core: the shared component.
        send_heartbeat: sends the HEARTBEAT (the mode machine knows its fields).
        boot_wall_s: the wall clock at boot.
        phase: when its HEARTBEAT and streams go out, as a fraction of their interval.
    """

    def __init__(self, core: Component, send_heartbeat: Callable[[], None], boot_wall_s: float,
                 phase: float) -> None:
        self.core, self.send_heartbeat = core, send_heartbeat
        self._streams = StreamSchedule(boot_wall_s, phase)
        self._overrides: dict[int, float] = {}
        self._next_heartbeat = boot_wall_s + phase * HEARTBEAT_S
        self._groups = group_messages(core.flavour)
        self.reschedule(boot_wall_s)

    def idle(self, wall: float) -> bool:
        """Nothing due at ``wall`` (two comparisons)."""
        return wall < self._next_heartbeat and wall < self._streams.earliest

    def send_due(self, wall: float) -> None:
        """Send the HEARTBEAT and stream messages due at ``wall``."""
        if wall >= self._next_heartbeat:
            self.send_heartbeat()
            self._next_heartbeat += HEARTBEAT_S
            if self._next_heartbeat <= wall:     # late (a stalled caller): no burst to catch up
                self._next_heartbeat = wall + HEARTBEAT_S
        for msg_id in self._streams.due(wall):
            self.send_message(msg_id, wall)

    def send_message(self, msg_id: int, wall: float) -> None:
        """Send message ``msg_id`` now."""
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.send_heartbeat()
            return
        self.core.telemetry.send(msg_id, self.core.state, wall)

    def reschedule(self, wall: float) -> None:
        """Stream intervals from the SRx parameters and the per-message overrides."""
        intervals: dict[int, float] = {}
        for key, ids in self._groups.items():
            hz = self.core.params[key]
            for msg_id in ids:
                intervals[msg_id] = 1.0 / hz if hz > 0 else 0.0
        intervals.update(self._overrides)
        intervals.pop(M.MAVLINK_MSG_ID_HEARTBEAT, None)
        self._streams.set(intervals, wall)

    # --- requests ---------------------------------------------------------------------------
    def request(self, msg_id: int) -> Callable[[object, float, float], Result]:
        """A command handler that sends message ``msg_id`` after its ACK."""
        return lambda msg, now, wall: (M.MAV_RESULT_ACCEPTED, lambda: self.send_message(msg_id, wall))

    def cmd_request_message(self, msg, now: float, wall: float) -> Result:
        """MAV_CMD_REQUEST_MESSAGE: param1 the message id."""
        msg_id = param_to_int(msg.param1)
        if msg_id is None or not self.core.telemetry.supports(msg_id):
            self.core.count("unsupported_request")
            return M.MAV_RESULT_UNSUPPORTED, None
        return M.MAV_RESULT_ACCEPTED, lambda: self.send_message(msg_id, wall)

    def cmd_set_message_interval(self, msg, now: float, wall: float) -> Result:
        """param1 message id, param2 interval in us (-1 off, 0 default)."""
        msg_id, interval = param_to_int(msg.param1), msg.param2
        if msg_id is None or not self.core.telemetry.supports(msg_id) \
                or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            self.core.count("unsupported_stream")
            return M.MAV_RESULT_UNSUPPORTED, None
        if not math.isfinite(interval) or interval < -1:
            self.core.count("bad_param")
            return M.MAV_RESULT_DENIED, None
        if interval == 0:
            self._overrides.pop(msg_id, None)
        else:
            self._overrides[msg_id] = 0.0 if interval < 0 else interval / 1e6
        self.reschedule(wall)
        return M.MAV_RESULT_ACCEPTED, None

    def cmd_get_message_interval(self, msg, now: float, wall: float) -> Result:
        """param1 message id -> MESSAGE_INTERVAL (us, -1 when off) after the ACK."""
        msg_id = param_to_int(msg.param1)
        if msg_id is None or not self.core.telemetry.supports(msg_id):
            self.core.count("unsupported_stream")
            return M.MAV_RESULT_UNSUPPORTED, None
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            interval_us = int(HEARTBEAT_S * 1e6)
        else:
            interval = self._streams.interval(msg_id)
            interval_us = -1 if interval is None else int(round(interval * 1e6))
        mav = self.core.mav
        return M.MAV_RESULT_ACCEPTED, lambda: mav.message_interval_send(msg_id, interval_us)

    def on_request_data_stream(self, msg: Message, now: float, wall: float) -> None:
        """REQUEST_DATA_STREAM sets the SRx rate of one group (ALL: of every group)."""
        rate = msg.req_message_rate if msg.start_stop else 0
        if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
            keys = list(GROUP_OF_STREAM.values())
        elif msg.req_stream_id in GROUP_OF_STREAM:
            keys = [GROUP_OF_STREAM[msg.req_stream_id]]
        else:
            self.core.count("unsupported_stream")
            return
        for key in keys:
            self.core.params.set_key(key, min(rate, 50))
        self.reschedule(wall)

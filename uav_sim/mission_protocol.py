"""The MAVLink mission protocol (https://mavlink.io/en/services/mission.html) over the
autopilot's own small mission store, as ArduPilot's ``MissionItemProtocol`` and PX4's
``MavlinkMissionManager`` answer it; what differs between them is the flavour's
:class:`~scc.flavours.base.MissionRules`. The vehicle never flies a mission (it has no AUTO
mode): the store is there so that a ground station's transfers complete as they do against the
real autopilot (QGroundControl downloads mission, fence and rally on every connect).

Download: MISSION_REQUEST_LIST -> MISSION_COUNT; MISSION_REQUEST_INT -> MISSION_ITEM_INT
(MISSION_REQUEST -> MISSION_ITEM, lat/lon in degrees); a seq past the end -> MISSION_COUNT
again, then MISSION_ACK MAV_MISSION_ERROR (ArduPilot's ``get_item``).
Upload: MISSION_COUNT -> MISSION_REQUEST_INT 0 .. n-1, each answered by MISSION_ITEM_INT (or
MISSION_ITEM) -> MISSION_ACK ACCEPTED; an item out of sequence -> MISSION_ACK
MAV_MISSION_INVALID_SEQUENCE (the upload goes on), too many items -> MAV_MISSION_NO_SPACE, an
unknown frame -> MAV_MISSION_UNSUPPORTED_FRAME, a latitude/longitude off the globe ->
MAV_MISSION_INVALID_PARAM5_X / 6_Y; no answer for ``retry_s`` -> the request again, for
``timeout_s`` -> MISSION_ACK MAV_MISSION_OPERATION_CANCELLED. While an upload runs, another
system's MISSION_COUNT or item and every download are MAV_MISSION_DENIED; a MISSION_ACK from
the uploader ends it. MISSION_CLEAR_ALL -> MISSION_ACK ACCEPTED.
Mission types: MISSION is stored; FENCE and RALLY download empty and clear, but an upload is
MAV_MISSION_UNSUPPORTED (the vehicle flies no geofence or rally point); any other type (ALL for
a list) is MAV_MISSION_UNSUPPORTED.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from scc.mavlink.ids import Message

from .component import Component

M = mavlink2
MISSION, FENCE, RALLY, ALL = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                              M.MAV_MISSION_TYPE_RALLY, M.MAV_MISSION_TYPE_ALL)
#: Frames of a mission item whose x/y are latitude/longitude.
GLOBAL_FRAMES = frozenset({
    M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
#: Frames a stored item may have: global ones and MAV_FRAME_MISSION (no position).
ITEM_FRAMES = GLOBAL_FRAMES | {M.MAV_FRAME_MISSION}


@dataclass(frozen=True)
class MissionItem:
    """One stored item, in MISSION_ITEM_INT's fields (x, y in degE7 for a global frame)."""

    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass
class Upload:
    """An upload under way: the vehicle requests item ``len(items)`` of ``count`` from
    ``partner`` (system, component); wall-clock times of the last item and the last request."""

    partner: tuple[int, int]
    count: int
    heard_s: float
    requested_s: float
    items: list[MissionItem] = field(default_factory=list)


def item_from(msg: Message) -> MissionItem:
    """A MISSION_ITEM_INT or MISSION_ITEM (lat/lon in degrees) as a stored item."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM" and msg.frame in GLOBAL_FRAMES:
        x, y = round(x * 1e7), round(y * 1e7)
    return MissionItem(msg.frame, msg.command, msg.autocontinue,
                       (msg.param1, msg.param2, msg.param3, msg.param4), int(x), int(y), msg.z)


def item_refusal(item: MissionItem) -> int | None:
    """The MAV_MISSION_RESULT refusing an uploaded item, None if it is stored."""
    if item.frame not in ITEM_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if item.frame in GLOBAL_FRAMES:
        if not abs(item.x) <= 900_000_000:
            return M.MAV_MISSION_INVALID_PARAM5_X
        if not abs(item.y) <= 1_800_000_000:
            return M.MAV_MISSION_INVALID_PARAM6_Y
    if any(math.isinf(p) for p in item.params) or not math.isfinite(item.z):
        return M.MAV_MISSION_INVALID             # NaN params mean "unset" in MAVLink
    return None


class MissionProtocol:
    """The mission messages of one autopilot; :meth:`check_transfer` (from ``poll``) re-requests
    and times out an upload."""

    def __init__(self, core: Component, home_e7: tuple[int, int], home_amsl_m: float) -> None:
        self.core, self.rules = core, core.flavour.mission   # a MissionRules
        self.mission: list[MissionItem] = []
        self.upload: Upload | None = None
        self.home = MissionItem(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 1, (0.0, 0.0, 0.0, 0.0),
                                home_e7[0], home_e7[1], home_amsl_m)
        self._due_s = math.inf                    # when the upload needs a resend or times out

    # --- what the store holds --------------------------------------------------------------------
    def items(self, mission_type: int) -> list[MissionItem]:
        """The items a download of ``mission_type`` sees (ArduPilot: home first)."""
        if mission_type != MISSION:
            return []
        if not self.rules.home_is_item_0:
            return self.mission
        return [self.home, *self.mission[1:]]

    # --- answers ------------------------------------------------------------------------------------
    def _ack(self, msg: Message, result: int, mission_type: int) -> None:
        if result != M.MAV_MISSION_ACCEPTED:
            self.core.count("mission_refused")
        self.core.mav.mission_ack_send(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                       mission_type)

    def _known(self, msg: Message) -> bool:
        """The message's mission type has a protocol here; otherwise MAV_MISSION_UNSUPPORTED."""
        if msg.mission_type in (MISSION, FENCE, RALLY):
            return True
        self._ack(msg, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
        return False

    def _busy(self, msg: Message) -> bool:
        """An upload runs: a download is MAV_MISSION_DENIED until it ends (ArduPilot)."""
        if self.upload is None:
            return False
        self._ack(msg, M.MAV_MISSION_DENIED, msg.mission_type)
        return True

    def on_request_list(self, msg: Message, now: float, wall: float) -> None:
        if self._known(msg) and not self._busy(msg):
            self.core.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(),
                                             len(self.items(msg.mission_type)), msg.mission_type)

    def on_request(self, msg: Message, now: float, wall: float) -> None:
        """MISSION_REQUEST_INT -> MISSION_ITEM_INT; MISSION_REQUEST -> MISSION_ITEM."""
        if not self._known(msg) or self._busy(msg):
            return
        items, src = self.items(msg.mission_type), (msg.get_srcSystem(), msg.get_srcComponent())
        if not 0 <= msg.seq < len(items):
            self.core.mav.mission_count_send(*src, len(items), msg.mission_type)
            self._ack(msg, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        it = items[msg.seq]
        if msg.get_type() == "MISSION_REQUEST_INT":
            self.core.mav.mission_item_int_send(*src, msg.seq, it.frame, it.command, 0,
                                                it.autocontinue, *it.params, it.x, it.y, it.z,
                                                msg.mission_type)
            return
        x, y = (it.x / 1e7, it.y / 1e7) if it.frame in GLOBAL_FRAMES else (it.x, it.y)
        self.core.mav.mission_item_send(*src, msg.seq, it.frame, it.command, 0, it.autocontinue,
                                        *it.params, x, y, it.z, msg.mission_type)

    def on_clear_all(self, msg: Message, now: float, wall: float) -> None:
        if msg.mission_type == ALL and self.rules.clears_all_types:
            msg_type = ALL
        elif not self._known(msg):
            return
        else:
            msg_type = msg.mission_type
        if self.upload is not None:
            self._ack(msg, M.MAV_MISSION_ERROR, msg_type)    # not while receiving (ArduPilot)
            return
        if msg_type in (MISSION, ALL):
            self.mission = []
        self._ack(msg, M.MAV_MISSION_ACCEPTED, msg_type)

    # --- upload ---------------------------------------------------------------------------------------
    def _from_partner(self, msg: Message) -> bool:
        up = self.upload
        return up is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == up.partner

    def on_count(self, msg: Message, now: float, wall: float) -> None:
        """MISSION_COUNT: an upload of ``count`` items starts (the uploader may restart it)."""
        if not self._known(msg):
            return
        if self.upload is not None and not self._from_partner(msg):
            self._ack(msg, M.MAV_MISSION_DENIED, msg.mission_type)
            return
        if msg.mission_type != MISSION:
            self._ack(msg, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return
        if msg.count > self.rules.capacity:
            self._ack(msg, M.MAV_MISSION_NO_SPACE, msg.mission_type)
            self.core.text(M.MAV_SEVERITY_WARNING,
                           f"Only {self.rules.capacity} items are supported", "mission", wall)
            return
        self.upload = None
        if msg.count == 0:
            self.mission = []
            self._ack(msg, M.MAV_MISSION_ACCEPTED, MISSION)
            return
        self.upload = Upload((msg.get_srcSystem(), msg.get_srcComponent()), msg.count, wall, wall)
        self._request(wall)

    def _request(self, wall: float) -> None:
        """Ask the uploader for its next item."""
        up = self.upload
        up.requested_s = wall
        self.core.mav.mission_request_int_send(*up.partner, len(up.items), MISSION)
        self._due_s = min(up.requested_s + self.rules.retry_s, up.heard_s + self.rules.timeout_s)

    def on_item(self, msg: Message, now: float, wall: float) -> None:
        """MISSION_ITEM_INT / MISSION_ITEM of the upload under way."""
        up = self.upload
        if up is None or msg.mission_type != MISSION:
            self.core.count("mission_refused")       # no upload of that type asked for it
            return
        if not self._from_partner(msg):
            self._ack(msg, M.MAV_MISSION_DENIED, MISSION)
            return
        if msg.seq != len(up.items):
            self._ack(msg, M.MAV_MISSION_INVALID_SEQUENCE, MISSION)
            return
        item = item_from(msg)
        why = item_refusal(item)
        if why is not None:
            self._end_upload()
            self._ack(msg, why, MISSION)
            return
        up.items.append(item)
        up.heard_s = wall
        if len(up.items) < up.count:
            self._request(wall)
            return
        self.mission = up.items
        self._end_upload()
        self._ack(msg, M.MAV_MISSION_ACCEPTED, MISSION)
        self.core.text(M.MAV_SEVERITY_INFO, "Flight plan received", "mission", wall)

    def on_ack(self, msg: Message, now: float, wall: float) -> None:
        """A MISSION_ACK from the uploader ends its upload (it gave up); others need nothing."""
        if self._from_partner(msg):
            self._end_upload()

    def _end_upload(self) -> None:
        self.upload, self._due_s = None, math.inf

    def check_transfer(self, wall: float) -> None:
        """Resend the request, or cancel the upload, when its time has come (O(1) otherwise)."""
        if wall < self._due_s:
            return
        up = self.upload
        if wall - up.heard_s >= self.rules.timeout_s:
            partner = up.partner
            self._end_upload()
            self.core.count("mission_timeout")
            self.core.mav.mission_ack_send(*partner, M.MAV_MISSION_OPERATION_CANCELLED, MISSION)
            self.core.text(M.MAV_SEVERITY_WARNING, "Mission upload timeout", "mission", wall)
            return
        self._request(wall)

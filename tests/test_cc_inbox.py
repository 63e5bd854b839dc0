"""cc.inbox: a vehicle's frames reach the fleet before the ground station, so that a GCS which
answers a vehicle's first HEARTBEAT at once (MAVProxy, QGroundControl: a REQUEST_MESSAGE) is
routed by the system id the CC has just learnt (the GCS reads on its own thread)."""
from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from cc.inbox import Inbox
from scc.flavours.ardupilot import ARDUPILOT
from scc.mavlink.heartbeat import send_heartbeat
from scc.mavlink.node import Node
from tests.test_fleet_lost import new_fleet
from tests.test_mavlink import parse

SYSID = 7


class _NoReportParts:
    """The slot round of a CC with no sensing under way: no frame is a report part."""

    def accept(self, j, msg) -> bool:
        return False


class _Gcs:
    """A ground-station output that notes, for each frame forwarded, which system id the
    fleet then routes that vehicle's link by (what the GCS's answer would find)."""

    def __init__(self, fleet) -> None:
        self.fleet, self.seen = fleet, []

    def forward(self, msg) -> None:
        self.seen.append((msg.get_type(), self.fleet.views[1].sysid))


def test_a_vehicles_first_heartbeat_is_known_to_the_fleet_before_the_gcs_sees_it():
    fleet = new_fleet([])
    gcs = _Gcs(fleet)
    inbox = Inbox(None, None, None, _NoReportParts(), fleet, None, None, gcs, lambda: 0.0)
    node = Node(SYSID, 1)
    send_heartbeat(node.mav, ARDUPILOT.base_mode("STABILIZE", False),
                   ARDUPILOT.custom_mode("STABILIZE"), M.MAV_STATE_STANDBY, ARDUPILOT.autopilot)
    assert fleet.views[1].sysid is None
    inbox.on_frames(1, parse(node.take_bytes()))
    assert gcs.seen == [("HEARTBEAT", SYSID)]

"""The CC's slot round (cc.slot_round): real MAVLink frames in (sent by the project's senders
as the ranging payload sends them), requests and the closed slot out; no bus, no clock."""
import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from cc.counters import SilCounters
from cc.slot_round import SlotRound
from scc.cc_core import CcCore
from scc.mavlink import ids
from scc.mavlink.heartbeat import send_heartbeat
from scc.mavlink.node import Node, make_mav
from scc.mavlink.ranging import report_parts

SLOT_S_MS = 100
QUIET = 8
"""With unit channel gains and every slot failed, configs/paper.yaml schedules nobody in slots
0..7 and every UAV_A from slot 8 on (the prediction's error grows until sensing pays)."""


@pytest.fixture
def round_(paper_world):
    rnd = SlotRound(CcCore(paper_world), SilCounters())
    for t in range(QUIET):
        rnd.plan(t, np.ones(paper_world.n_beacon), t * SLOT_S_MS, _sysids(paper_world))
        rnd.close()
    return rnd


def _sysids(w):
    return {j: 1 for j in range(1, w.n_uav + 1)}       # every vehicle system id 1, as SITLs


def _plan(rnd, t):
    w = rnd.core.world
    return rnd.plan(t, np.ones(w.n_beacon), t * SLOT_S_MS, _sysids(w))


def _report(rnd, uav, slot_ms, base=100.0, sysid=1):
    """UAV_A uav's report of slot_ms as its payload sends it: three blobs (one per beacon
    link), ranges base+1, base+2, base+3 to its triple; parsed into pymavlink messages."""
    payload = make_mav(sysid, ids.SENSING_COMPONENT_ID)
    blobs = report_parts(payload, slot_ms, rnd.triples[uav],
                         [base + 1, base + 2, base + 3], (0.5, -0.25), (0.125, 0.75), 100.0)
    parser = make_mav(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)
    return [parser.parse_buffer(blob) for blob in blobs]


def _feed(rnd, uav, msgs):
    for msg in msgs:
        assert rnd.accept(uav, msg)


def test_requests_go_to_the_scheduled_payloads_with_their_allocation(round_):
    req = _plan(round_, QUIET)
    assert req.scheduled == list(range(1, 9))
    theta = round_.core.last_plan.theta
    assert req.alloc.slot == QUIET and len(req.alloc.links) == 3 * 8
    assert req.alloc.links[4] == (2, 1, float(theta[1, 1]))
    cc = Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)
    uav, build = req.requests[2]
    build(cc.mav)
    (msg,) = make_mav(1, 1).parse_buffer(cc.take_bytes())
    assert uav == 3 and msg.get_type() == "COMMAND_LONG"
    assert msg.command == mavlink2.MAV_CMD_REQUEST_MESSAGE
    assert (msg.target_system, msg.target_component) == (1, ids.SENSING_COMPONENT_ID)
    assert msg.param2 == QUIET * SLOT_S_MS


def test_a_complete_report_closes_with_its_ranges_and_kinematics(round_):
    _plan(round_, QUIET)
    for blob in _report(round_, 2, QUIET * SLOT_S_MS):
        _feed(round_, 2, blob)
    cmd = round_.close()
    assert list(np.flatnonzero(cmd.success) + 1) == [2]
    cl = round_.core.last_close
    np.testing.assert_array_equal(cl.ranges[1], [101.0, 102.0, 103.0])
    np.testing.assert_array_equal(cl.kin[1], [0.5, -0.25, 0.125, 0.75])
    assert cmd.u.shape == (8, 2) and cmd.slot == QUIET


def test_parts_are_the_uav_of_the_link_they_came_on_not_of_their_system_id(round_):
    _plan(round_, QUIET)
    for blob in _report(round_, 3, QUIET * SLOT_S_MS, base=300.0, sysid=1):
        _feed(round_, 3, blob)
    for blob in _report(round_, 5, QUIET * SLOT_S_MS, base=500.0, sysid=1):
        _feed(round_, 5, blob)
    cmd = round_.close()
    assert list(np.flatnonzero(cmd.success) + 1) == [3, 5]
    cl = round_.core.last_close
    np.testing.assert_array_equal(cl.ranges[2], [301.0, 302.0, 303.0])
    np.testing.assert_array_equal(cl.ranges[4], [501.0, 502.0, 503.0])
    assert not cmd.success[0]                 # system id 1 is not UAV_A 1


def test_a_missing_part_is_no_success(round_):
    _plan(round_, QUIET)
    blobs = _report(round_, 4, QUIET * SLOT_S_MS)
    for blob in blobs[:2]:                    # the third beacon link's range never came
        _feed(round_, 4, blob)
    assert not round_.close().success[3]


def test_a_repeated_part_counts_once(round_):
    _plan(round_, QUIET)
    b0, b1, _ = _report(round_, 6, QUIET * SLOT_S_MS)
    for blob in (b0, b1, b1):                 # three range parts, two of them the same
        _feed(round_, 6, blob)
    assert round_.assembler.rejected["duplicate"] == 1
    assert not round_.close().success[5]


def test_a_part_after_the_report_deadline_is_late(round_):
    _plan(round_, QUIET)
    b0, b1, b2 = _report(round_, 1, QUIET * SLOT_S_MS)
    _feed(round_, 1, b0)
    _feed(round_, 1, b1)
    round_.close_reports()                    # the report deadline
    _feed(round_, 1, b2)
    assert not round_.close().success[0]
    assert round_.rejected() == {"report_late": 1, "report_parts_late": 1}


def test_a_part_of_an_older_slot_is_late(round_):
    old = _report(round_, 7, (QUIET - 1) * SLOT_S_MS)
    _plan(round_, QUIET)
    for blob in old:
        _feed(round_, 7, blob)
    assert not round_.close().success[6]
    assert round_.assembler.rejected["late"] == 5        # 3 ranges, the velocity, the acceleration
    assert round_.assembler.late_parts == 3              # one per beacon link


def test_a_report_nobody_asked_for_is_counted_not_used(paper_world):
    rnd = SlotRound(CcCore(paper_world), SilCounters())
    _plan(rnd, 0)                             # nobody scheduled in slot 0
    for blob in _report(rnd, 2, 0):
        _feed(rnd, 2, blob)
    assert not rnd.close().success.any()
    assert rnd.tally.rejected == {"unrequested_report": 1}


def test_autopilot_frames_are_not_the_rounds(round_):
    _plan(round_, QUIET)
    ap = Node(1, ids.AUTOPILOT_COMPONENT_ID)
    send_heartbeat(ap.mav, 0, 0, mavlink2.MAV_STATE_ACTIVE, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)
    (msg,) = make_mav(255, 190).parse_buffer(ap.take_bytes())
    assert not round_.accept(1, msg)

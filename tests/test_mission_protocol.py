"""The mission protocol of the simulated autopilot, through real pymavlink frames, for both
flavours (https://mavlink.io/en/services/mission.html; ArduPilot's MissionItemProtocol, PX4's
MavlinkMissionManager): what QGroundControl's connect sequence downloads, upload and read-back
with int and float items, the error answers, the vehicle's re-requests and timeout, clear.
MAVSDK's MissionRaw runs the same against a vehicle process in tests/test_interop_mavsdk.py."""
from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from scc.mavlink.node import make_mav
from tests.test_autopilot import BOOT, FLAVOURS, UAV, msgs, packed, vehicle

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
GLOBAL_REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def mission_msgs(v, frame: bytes, wall: float = BOOT + 1) -> list:
    return [m for m in msgs(v.handle(frame, wall)) if m.get_type().startswith("MISSION")]


def item_int(gcs, seq: int, lat: int = -353600000, lon: int = 1491600000, alt: float = 10.0,
             frame: int = GLOBAL_REL) -> bytes:
    return packed(gcs, "mission_item_int", UAV, 1, seq, frame, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                  0.0, 0.0, 0.0, 0.0, lat, lon, alt, MISSION)


def answer(ms: list) -> tuple:
    """(type, the field that matters) of each mission message."""
    key = {"MISSION_COUNT": "count", "MISSION_ACK": "type", "MISSION_REQUEST_INT": "seq"}
    return tuple((m.get_type(), getattr(m, key.get(m.get_type(), "seq"))) for m in ms)


@pytest.fixture
def gcs():
    return make_mav(255, 190)            # QGroundControl's ids


@pytest.mark.parametrize("name", FLAVOURS)
def test_qgroundcontrols_connect_downloads_answered(paper_world, gcs, name):
    """Mission, fence and rally lists (QGC asks for all three on connect); ALL is no type."""
    v = vehicle(paper_world, name)
    home = 1 if name == "ardupilot" else 0                 # ArduPilot's item 0 is home
    counts = [answer(mission_msgs(v, packed(gcs, "mission_request_list", UAV, 1, t))) for t in (MISSION, FENCE, RALLY)]
    assert counts == [(("MISSION_COUNT", home),), (("MISSION_COUNT", 0),), (("MISSION_COUNT", 0),)]
    assert answer(mission_msgs(v, packed(gcs, "mission_request_list", UAV, 1, ALL))) == (
        ("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED),)
    if home:
        (item,) = mission_msgs(v, packed(gcs, "mission_request_int", UAV, 1, 0, MISSION))
        (lat, lon), alt = paper_world_home(v), v.autopilot.setup.origin.alt_m
        assert (item.command, item.frame, item.x, item.y, item.z) == (M.MAV_CMD_NAV_WAYPOINT, 0, lat, lon, alt)
    ms = mission_msgs(v, packed(gcs, "mission_request_int", UAV, 1, home, MISSION))   # past the end
    assert answer(ms) == (("MISSION_COUNT", home), ("MISSION_ACK", M.MAV_MISSION_ERROR))


def paper_world_home(v) -> tuple[int, int]:
    setup = v.autopilot.setup
    return setup.origin.to_global_e7(*setup.home_ne)


@pytest.mark.parametrize("name", FLAVOURS)
def test_upload_then_download_int_and_float_items(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    assert answer(mission_msgs(v, packed(gcs, "mission_count", UAV, 1, 3, MISSION))) == (("MISSION_REQUEST_INT", 0),)
    assert answer(mission_msgs(v, item_int(gcs, 0))) == (("MISSION_REQUEST_INT", 1),)
    assert answer(mission_msgs(v, item_int(gcs, 2))) == (("MISSION_ACK", M.MAV_MISSION_INVALID_SEQUENCE),)
    float_item = packed(gcs, "mission_item", UAV, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0, -35.3601, 149.1602, 12.0, MISSION)
    assert answer(mission_msgs(v, float_item)) == (("MISSION_REQUEST_INT", 2),)
    assert answer(mission_msgs(v, item_int(gcs, 2, lat=-353602000, alt=14.0))) == (("MISSION_ACK", 0),)
    (count,) = mission_msgs(v, packed(gcs, "mission_request_list", UAV, 1, MISSION))
    assert count.count == 3
    (it1,) = mission_msgs(v, packed(gcs, "mission_request_int", UAV, 1, 1, MISSION))
    assert (it1.frame, it1.z) == (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 12.0)
    assert (it1.x, it1.y) == pytest.approx((-353601000, 1491602000), abs=40)   # float32 degrees
    (it2,) = mission_msgs(v, packed(gcs, "mission_request", UAV, 1, 2, MISSION))   # float download
    assert it2.get_type() == "MISSION_ITEM"
    assert (it2.x, it2.y, it2.z) == pytest.approx((-35.3602, 149.16, 14.0), abs=4e-6)
    (it0,) = mission_msgs(v, packed(gcs, "mission_request_int", UAV, 1, 0, MISSION))
    assert (it0.x, it0.z) == ((paper_world_home(v)[0], v.autopilot.setup.origin.alt_m) if name == "ardupilot"
                              else (-353600000, 10.0))           # ArduPilot's item 0 reads as home
    assert answer(mission_msgs(v, packed(gcs, "mission_clear_all", UAV, 1, MISSION))) == (("MISSION_ACK", 0),)
    (count,) = mission_msgs(v, packed(gcs, "mission_request_list", UAV, 1, MISSION))
    assert count.count == (1 if name == "ardupilot" else 0)


@pytest.mark.parametrize("name", FLAVOURS)
def test_refusals_answer_the_right_mission_result(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    other = make_mav(245, 190)
    capacity = v.autopilot.flavour.mission.capacity
    assert answer(mission_msgs(v, packed(gcs, "mission_count", UAV, 1, capacity + 1, MISSION))) == (
        ("MISSION_ACK", M.MAV_MISSION_NO_SPACE),)
    assert answer(mission_msgs(v, packed(gcs, "mission_count", UAV, 1, 1, FENCE))) == (
        ("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED),)                 # no geofence flown
    mission_msgs(v, packed(gcs, "mission_count", UAV, 1, 2, MISSION))
    assert answer(mission_msgs(v, packed(other, "mission_count", UAV, 1, 1, MISSION))) == (
        ("MISSION_ACK", M.MAV_MISSION_DENIED),)                      # someone else is uploading
    assert answer(mission_msgs(v, item_int(other, 0))) == (("MISSION_ACK", M.MAV_MISSION_DENIED),)
    assert answer(mission_msgs(v, packed(other, "mission_request_list", UAV, 1, MISSION))) == (
        ("MISSION_ACK", M.MAV_MISSION_DENIED),)
    assert answer(mission_msgs(v, item_int(gcs, 0, frame=M.MAV_FRAME_LOCAL_NED))) == (
        ("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED_FRAME),)            # and the upload ends
    assert answer(mission_msgs(v, packed(other, "mission_request_list", UAV, 1, MISSION)))[0][0] == "MISSION_COUNT"
    mission_msgs(v, packed(gcs, "mission_count", UAV, 1, 1, MISSION))
    assert answer(mission_msgs(v, item_int(gcs, 0, lat=950_000_000))) == (
        ("MISSION_ACK", M.MAV_MISSION_INVALID_PARAM5_X),)
    clear_all = answer(mission_msgs(v, packed(gcs, "mission_clear_all", UAV, 1, ALL)))
    assert clear_all == (("MISSION_ACK", M.MAV_MISSION_ACCEPTED if name == "px4" else M.MAV_MISSION_UNSUPPORTED),)
    assert v.autopilot.counters["mission_refused"] == 7 + (name == "ardupilot")
    assert v.autopilot.counters["unhandled_message"] == 0


@pytest.mark.parametrize("name", FLAVOURS)
def test_the_vehicle_asks_again_then_gives_up_an_upload(paper_world, gcs, name):
    v = vehicle(paper_world, name)
    rules = v.autopilot.flavour.mission
    start = BOOT + 1
    mission_msgs(v, packed(gcs, "mission_count", UAV, 1, 2, MISSION), start)
    assert answer([m for m in msgs(v.poll(start + 0.5 * rules.retry_s)) if m.get_type().startswith("MISSION")]) == ()
    again = [m for m in msgs(v.poll(start + rules.retry_s + 0.01)) if m.get_type().startswith("MISSION")]
    assert answer(again) == (("MISSION_REQUEST_INT", 0),)
    mission_msgs(v, item_int(gcs, 0), start + 2.0)                    # an answer restarts the clock
    assert answer([m for m in msgs(v.poll(start + 2.0 + rules.timeout_s - 0.1))
                   if m.get_type() == "MISSION_ACK"]) == ()
    gone = [m for m in msgs(v.poll(start + 2.0 + rules.timeout_s + 0.01)) if m.get_type() == "MISSION_ACK"]
    assert answer(gone) == (("MISSION_ACK", M.MAV_MISSION_OPERATION_CANCELLED),)
    assert v.autopilot.counters["mission_timeout"] == 1
    (count,) = mission_msgs(v, packed(gcs, "mission_request_list", UAV, 1, MISSION), start + 20)
    assert count.count == (1 if name == "ardupilot" else 0)          # the half upload is not kept

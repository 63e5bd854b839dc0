"""MAVSDK (the native C++ MAVSDK through ``mavsdk`` 4.x) drives a standalone vehicle process,
as a new user would, for both autopilot flavours: discovery, mode names, armed state,
position/velocity, health, params, the mission protocol (MissionRaw: mission, fence and rally
downloads as QGroundControl makes them on connect, an upload read back, a clear), arming,
take-off, offboard acceleration and velocity setpoints, ``Offboard.stop()`` / ``Action.hold()``
(MAVSDK's FlightMode::Hold is ArduCopter LOITER: it shows as Hold, BRAKE would show as Unknown),
and the setpoint-loss failsafe (landing and disarming are covered by tests/test_autopilot.py)."""
from __future__ import annotations

import time

import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import AccelerationNed, Offboard, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

from tests.interop import free_udp_port, standalone_vehicle  # noqa: E402

TAKEOFF_M = 3.0


def wait_for(what: str, check, timeout: float = 15.0, period: float = 0.1):
    """Poll ``check()`` until it returns something truthy; fail naming ``what``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(period)
    raise AssertionError(f"timed out waiting for {what}")


def ned(tel: Telemetry):
    return tel.position_velocity_ned()


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_mavsdk_flies_the_vehicle(flavour):
    port = free_udp_port()
    with standalone_vehicle(flavour, port):
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
            system = sdk.first_autopilot(30.0)
            assert system is not None, "MAVSDK found no autopilot"
            transfer_missions(flavour, MissionRaw(system))
            fly(flavour, Telemetry(system), Action(system), Offboard(system), Param(system))
        finally:
            sdk.destroy()


def transfer_missions(flavour: str, mission: MissionRaw) -> None:
    """Download, upload, read back, clear: ArduPilot's item 0 is home (its upload's item 0 is
    a placeholder that reads back as home), PX4 has none."""
    home = [(0, 16, 0, -353720645, 1491732057, 584.0)] if flavour == "ardupilot" else []
    fields = lambda items: [(i.seq, i.command, i.frame, i.x, i.y, i.z) for i in items]  # noqa: E731
    assert fields(mission.download_mission()) == home
    assert mission.download_geofence() == [] and mission.download_rallypoints() == []
    plan = [MissionItem(seq=i, frame=6, command=16, current=int(i == 0), autocontinue=1,
                        x=-353600000 - 1000 * i, y=1491600000 + 1000 * i, z=10.0 + i) for i in range(3)]
    mission.upload_mission(plan)
    got = fields(mission.download_mission())
    assert got == home + fields(plan)[len(home):]
    mission.clear_mission()
    assert fields(mission.download_mission()) == home


def fly(flavour: str, tel: Telemetry, act: Action, off: Offboard, param: Param) -> None:
    boot_mode = FlightMode.STABILIZED if flavour == "ardupilot" else FlightMode.HOLD
    wait_for("the boot flight mode", lambda: tel.flight_mode() == boot_mode)
    assert not tel.armed()
    health = wait_for("health all OK", lambda: tel.health_all_ok() and tel.health())
    assert health.is_global_position_ok and health.is_home_position_ok and health.is_armable
    home = tel.home()
    assert home.latitude_deg == pytest.approx(-35.37, abs=0.05) and home.absolute_altitude_m == pytest.approx(584.0)
    assert tel.landed_state() == LandedState.ON_GROUND
    tel.set_rate_position_velocity_ned(10.0)                 # SET_MESSAGE_INTERVAL (1 Hz default)
    tel.set_rate_position(10.0)

    # the failsafe: short timeout, hold action (MAVSDK names ArduCopter BRAKE "Unknown")
    timeout_param = "GUID_TIMEOUT" if flavour == "ardupilot" else "COM_OF_LOSS_T"
    param.set_param_float(timeout_param, 1.0)
    assert param.get_param_float(timeout_param) == pytest.approx(1.0)
    if flavour == "ardupilot":
        param.set_param_int("SCC_FS_ACT", 2)                   # LOITER, MAVSDK's "Hold"
        assert param.get_param_int("SCC_FS_ACT") == 2

    act.set_takeoff_altitude(TAKEOFF_M)
    act.arm()
    wait_for("armed", tel.armed)
    act.takeoff()
    wait_for("the take-off height", lambda: abs(-ned(tel).position.down_m - TAKEOFF_M) < 0.2, timeout=20)
    wait_for("in air", lambda: tel.landed_state() == LandedState.IN_AIR)

    # the paper's process noise (eq. 11) jolts the vehicle once a second: margins allow for it
    off.set_acceleration_ned(AccelerationNed(3.0, 0.0, 0.0))
    start = ned(tel)
    off.start()
    wait_for("offboard", lambda: tel.flight_mode() == FlightMode.OFFBOARD, timeout=5)
    time.sleep(2.5)
    moved = ned(tel)
    assert moved.velocity.north_m_s > start.velocity.north_m_s + 4.5
    assert moved.position.north_m > start.position.north_m + 4.0

    off.set_velocity_ned(VelocityNedYaw(0.0, 3.0, 0.0, 0.0))
    time.sleep(3.0)
    flown = ned(tel)
    assert flown.velocity.east_m_s == pytest.approx(3.0, abs=1.2)
    assert flown.position.east_m > moved.position.east_m + 5.0
    assert -flown.position.down_m == pytest.approx(TAKEOFF_M, abs=0.3)

    off.stop()
    wait_for("hold after Offboard.stop()", lambda: tel.flight_mode() == FlightMode.HOLD, timeout=5)
    wait_for("stopped", lambda: abs(ned(tel).velocity.east_m_s) < 1.0, timeout=10)

    # Action.hold() from OFFBOARD: MAVSDK's Hold is LOITER / AUTO.LOITER (BRAKE shows as Unknown)
    off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    off.start()
    wait_for("offboard before hold()", lambda: tel.flight_mode() == FlightMode.OFFBOARD, timeout=5)
    act.hold()
    wait_for("hold after Action.hold()", lambda: tel.flight_mode() == FlightMode.HOLD, timeout=5)

    # setpoints stop without a mode change: the failsafe takes the vehicle to Hold
    off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
    off.start()
    wait_for("offboard again", lambda: tel.flight_mode() == FlightMode.OFFBOARD, timeout=5)
    off.destroy()                                             # MAVSDK stops streaming
    wait_for("the setpoint-loss failsafe", lambda: tel.flight_mode() == FlightMode.HOLD, timeout=6)
    assert "failsafe" in tel.status_text().text.lower()

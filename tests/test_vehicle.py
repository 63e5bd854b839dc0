"""A clocked (SIL) vehicle: truth bit-exact with the batch engine's step, one noise draw per
slot whatever the mode, the SIL clock for physics and failsafe, the lockstep wait."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from scc import streams
from scc.models.dynamics import step_truth
from scc.flavours import flavour as flavour_named
from scc.mavlink import commands, ids, setpoints
from scc.mavlink.fields import to_float32
from scc.mavlink.node import Node
from tests.interop import free_udp_port, standalone_vehicle
from tests.test_mavlink import receiver, sent
from uav_sim.flight import Guidance
from uav_sim.vehicle import SimVehicle, default_sysid

UAV, SEED, BOOT = 4, 2, 500.0


@pytest.fixture
def cc() -> Node:
    return Node(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID)


def ready(world, cc, flavour: str = "ardupilot") -> SimVehicle:
    """Armed in GUIDED (as today's CC does it), clocked, first tick at slot 0."""
    v = SimVehicle(world, UAV, SEED, flavour=flavour, boot_wall_s=BOOT)
    v.handle(sent(cc, commands.send_arm, UAV, True), BOOT)
    v.handle(sent(cc, commands.send_set_mode, UAV, ids.MODE_OFFBOARD), BOOT)
    assert v.autopilot.mode == "GUIDED" and v.autopilot.armed
    v.tick(0, 0.0)
    return v


def batch_step(world, x, u, z):
    out = np.empty(6)
    p = world.plant
    step_truth(p.a, p.b, p.q_w_chol, x, np.array([to_float32(u[0]), to_float32(u[1])]), z, out)
    return out


def test_default_sysid_wraps_into_1_254():
    assert [default_sysid(j) for j in (1, 254, 255, 508, 509)] == [1, 254, 1, 254, 1]


def test_held_acceleration_slots_are_bit_exact_with_the_batch_step(paper_world, cc):
    v = ready(paper_world, cc)
    noise = streams.process_noise(SEED, UAV)
    rng = np.random.default_rng(7)
    x = np.zeros(6)
    wall = BOOT + 1
    for t in range(1, 40):
        u = rng.normal(0, 2, 2)
        for resend in range(3):                  # real time: the CC re-sends the same target
            wall += 0.1
            v.handle(sent(cc, setpoints.send_accel_target, UAV, v.slot_ms(t - 1), *u), wall)
            v.tick(t - 1, (t - 1) + 0.25 * resend)   # sub-slot ticks only move the clock
        v.tick(t, float(t))
        x = batch_step(paper_world, x, u, noise.next())
        assert np.array_equal(v.x, x), t
    assert v.slot == 39


def test_one_noise_draw_per_slot_whatever_the_mode(paper_world, cc):
    v = ready(paper_world, cc)
    for t in range(1, 12):
        if t == 4:
            v.handle(sent(cc, commands.send_set_mode, UAV, 5), BOOT + t)           # LOITER
        if t == 8:
            v.handle(sent(cc, commands.send_set_mode, UAV, 4), BOOT + t)           # GUIDED again
        if t not in range(4, 8):
            v.handle(sent(cc, setpoints.send_accel_target, UAV, v.slot_ms(t - 1), 0.2, 0.1), BOOT + t)
        v.tick(t, float(t))
    fresh = streams.process_noise(SEED, UAV).take(12)
    assert np.array_equal(v.process.next(), fresh[11])


def test_first_tick_after_slot_zero_skips_the_earlier_draws(paper_world):
    v = SimVehicle(paper_world, UAV, SEED, boot_wall_s=BOOT)
    v.tick(5, 5.0)
    assert v.slot == 5 and np.array_equal(v.process.next(), streams.process_noise(SEED, UAV).take(6)[5])


def test_noise_applies_from_slot_zero_even_on_the_ground(paper_world):
    v = SimVehicle(paper_world, UAV, SEED, boot_wall_s=BOOT)
    v.tick(0, 0.0)
    v.tick(1, 1.0)
    z = streams.process_noise(SEED, UAV).next()
    assert np.array_equal(v.x, batch_step(paper_world, np.zeros(6), (0.0, 0.0), z))


def test_awaits_setpoint_for_the_previous_slot(paper_world, cc):
    v = ready(paper_world, cc)
    assert not v.awaits_setpoint(0)
    assert v.awaits_setpoint(1)
    assert v.awaits_setpoint(0, sub=1)                # sub-slot ticks of slot 0 follow u_0
    v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, 0.1, 0.0), BOOT + 1)
    assert not v.awaits_setpoint(1) and v.awaits_setpoint(2)
    assert not v.awaits_setpoint(0, sub=3) and v.awaits_setpoint(1, sub=1)
    v.handle(sent(cc, commands.send_set_mode, UAV, 5), BOOT + 1)
    assert not v.awaits_setpoint(2)                                       # not in GUIDED


def test_failsafe_runs_on_the_sil_clock_not_the_wall_clock(paper_world, cc):
    v = ready(paper_world, cc)
    v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, 0.5, 0.0), BOOT + 1)
    v.poll(BOOT + 100.0)                                                  # wall time flies by
    v.handle(b"", BOOT + 200.0)
    assert v.autopilot.mode == "GUIDED"
    for t in (1, 2, 3):
        v.tick(t, float(t))
    assert v.autopilot.mode == "GUIDED"                                   # 3 s: not more than 3 s
    frames = v.tick(3, 3.2)                                               # sub-slot tick past it
    assert v.autopilot.mode == "BRAKE" and v.autopilot.in_failsafe
    texts = [m for f in frames for m in receiver().feed(f) if m.get_type() == "STATUSTEXT"]
    assert len(texts) == 1 and texts[0].severity == M.MAV_SEVERITY_CRITICAL


def heartbeat_modes(frames: list[bytes]) -> list[str]:
    return [mavutil.mode_string_v10(m) for f in frames for m in receiver().feed(f)
            if m.get_type() == "HEARTBEAT"]


def test_lockstep_heartbeat_is_one_per_second_of_sim_time_and_none_while_down(paper_world, cc):
    v = ready(paper_world, cc)
    v.poll(BOOT + 0.5)                       # the wall-clock HEARTBEAT of boot is out of the way
    assert heartbeat_modes(v.sim_heartbeat(0.0)) == ["GUIDED"]
    assert v.sim_heartbeat(0.0) == [] and v.sim_heartbeat(0.5) == []     # once a second only
    beats = [t for t in (1.0, 1.5, 2.0, 2.5, 3.0) if heartbeat_modes(v.sim_heartbeat(t))]
    assert beats == [1.0, 2.0, 3.0]          # the slot ticks 1 s apart, none between
    # prelude + t dt: a whole second apart up to rounding, still due
    assert heartbeat_modes(v.sim_heartbeat(24.3)) and heartbeat_modes(v.sim_heartbeat(25.3 - 1e-12))
    v.shut_down()
    assert v.sim_heartbeat(30.0) == []       # an autopilot that is down says nothing
    v.boot(BOOT + 40.0, sim_s=40.0)
    assert heartbeat_modes(v.sim_heartbeat(40.0)) == ["STABILIZE"]   # booted, in its boot mode


def test_failsafe_takes_effect_at_the_timeout_inside_the_slot(paper_world, cc):
    v = ready(paper_world, cc)
    v.autopilot.params.set_key("failsafe_timeout_s", 2.5)
    v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, 0.5, 0.0), BOOT + 1)
    v.tick(1, 1.0)
    v.tick(2, 2.0)
    before = v.flight.x.copy(), v.flight.altitude
    accel = v.autopilot.guidance
    v.tick(3, 3.0)                                        # times out at 2.5 s
    assert v.autopilot.mode == "BRAKE"
    # the same slot flown by hand: 0.5 s on the target, 0.5 s braking, then the slot's noise
    from uav_sim.flight import FlightModel
    ref = FlightModel(paper_world.scenario.dynamics.lag_time_constant_s, v.flight.accel_limit)
    ref.x[:], ref.altitude = before
    ref.advance(0.5, accel, horizontal_on_ground=True)
    ref.advance(0.5, v.autopilot.guidance, horizontal_on_ground=True)
    ref.add_noise(paper_world.plant.q_w_chol, streams.process_noise(SEED, UAV).take(3)[2])
    np.testing.assert_allclose(v.x, ref.x, rtol=0, atol=1e-12)
    assert v.autopilot.guidance == Guidance("stop", up_mps=v.autopilot.params["climb_mps"],
                                            down_mps=v.autopilot.params["descent_mps"])


def test_tick_on_a_free_running_vehicle_is_an_error(paper_world):
    v = SimVehicle(paper_world, UAV, SEED, clocked=False, boot_wall_s=BOOT)
    with pytest.raises(RuntimeError):
        v.tick(0, 0.0)


def test_flight_phase_ticks_fly_on_the_sil_clock_without_noise(paper_world, cc):
    """The CC's lockstep flight phase: ticks of slot -1 carry sim time; the vehicle takes off on
    it (not on the wall clock), stays exactly at its HP, then slot 0 restarts the clock."""
    v = SimVehicle(paper_world, UAV, SEED, boot_wall_s=BOOT)
    v.handle(sent(cc, commands.send_set_mode, UAV, ids.MODE_OFFBOARD), BOOT)
    v.handle(sent(cc, commands.send_arm, UAV, True), BOOT)
    v.tick(-1, -1.0)
    v.handle(sent(cc, commands.send_command_long, UAV, 1, 22, 0, 0, 0, 0, 0, 0, 50.0), BOOT + 0.1)
    v.poll(BOOT + 500.0)                                   # the wall clock does not fly it
    assert v.altitude_m == 0.0
    for n in range(1, 301):
        v.tick(-1, -1.0 + n * 0.1)
    assert v.altitude_m == pytest.approx(50.0, abs=0.05)
    assert np.array_equal(v.x, np.zeros(6)) and v.slot == -1
    v.tick(0, 0.0)
    v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, 0.3, 0.0), BOOT + 600)
    v.tick(1, 1.0)
    assert np.array_equal(v.x, batch_step(paper_world, np.zeros(6), (0.3, 0.0),
                                          streams.process_noise(SEED, UAV).next()))
    assert v.autopilot.mode == "GUIDED"                    # no failsafe from the clock restart


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_heartbeat_never_stalls_through_arm_and_takeoff(flavour):
    """A standalone vehicle process over loopback UDP: HEARTBEAT at 1 Hz with no gap over
    1.5 s from its first through mode change, arming and the first airborne steps (the first
    take-off used to discretise the model with python-control inside the vehicle's loop), and
    the armed flag in the HEARTBEAT that follows the arm's ACK."""
    fl = flavour_named(flavour)
    port = free_udp_port()
    with standalone_vehicle(flavour, port, 3):
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                         source_component=190)
        beats: list[tuple[float, int]] = []           # (arrival, base_mode)
        acks: dict[int, int] = {}

        def pump(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                msg = gcs.recv_match(type=["HEARTBEAT", "COMMAND_ACK"], blocking=True, timeout=0.05)
                if msg is None:
                    continue
                if msg.get_type() == "HEARTBEAT":
                    beats.append((time.monotonic(), msg.base_mode))
                else:
                    acks[msg.command] = msg.result

        def command(cmd: int, *params: float) -> None:
            values = list(params) + [0.0] * (7 - len(params))
            gcs.mav.command_long_send(3, 1, cmd, 0, *values)

        pump(2.5)                                      # boot: the vehicle found us
        assert beats, "no HEARTBEAT from the vehicle"
        if not fl.arms_before_mission_mode:
            mode = fl.command(fl.takeoff_mode)
            command(M.MAV_CMD_DO_SET_MODE, mode.base_mode, mode.main, mode.sub)
            pump(0.5)
        command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        pump(0.3)
        armed_at = len(beats)
        command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                fl.takeoff_param7(5.0, 0.0) if not fl.takeoff_switches_mode else math.nan)
        pump(6.0)
    assert acks.get(M.MAV_CMD_COMPONENT_ARM_DISARM) == 0 and acks.get(M.MAV_CMD_NAV_TAKEOFF) == 0
    gaps = [b[0] - a[0] for a, b in zip(beats, beats[1:])]
    assert max(gaps) <= 1.5, f"HEARTBEAT gap of {max(gaps):.2f} s"
    assert len(beats) >= 8
    assert all(bm & M.MAV_MODE_FLAG_SAFETY_ARMED for _, bm in beats[armed_at:])


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_vehicle_flies_every_law_without_python_control(paper_world, cc, monkeypatch, flavour):
    """Built, the vehicle needs nothing more to fly: with python-control made unimportable
    (as a vehicle process must never load it) it arms, takes off, flies a velocity target and
    brakes, at sub-steps of several lengths."""
    import sys
    monkeypatch.setitem(sys.modules, "control", None)     # `import control` raises ImportError
    fl = flavour_named(flavour)
    v = SimVehicle(paper_world, UAV, SEED, flavour=flavour, clocked=False, boot_wall_s=BOOT)
    wall = BOOT
    if not fl.arms_before_mission_mode:
        mode = fl.command(fl.takeoff_mode)
        v.handle(sent(cc, commands.send_mode_command, UAV, mode.base_mode, mode.main, mode.sub), wall)
    v.handle(sent(cc, commands.send_arm, UAV, True), wall)
    height = fl.takeoff_param7(3.0, v.autopilot.telemetry.ident.origin.alt_m)
    v.handle(sent(cc, commands.send_command_long, UAV, 1, M.MAV_CMD_NAV_TAKEOFF,
                  0, 0, 0, math.nan, math.nan, math.nan, height), wall)
    for step in (0.02, 0.013, 0.05, 0.2):                   # polls at uneven intervals
        for _ in range(20):
            wall += step
            v.poll(wall)
    assert v.autopilot.armed and v.altitude_m > 2.5
    v.flight.advance(0.137, Guidance("velocity", (1.0, 0.0)))   # a sub-step length of its own
    assert 0.0 < v.x[2] < 1.0

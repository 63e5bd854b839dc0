"""Lockstep over --mavlink: a setpoint that overtakes its tick waits for it (uav_sim.setpoint_hold)."""
from __future__ import annotations

import numpy as np

from scc import streams
from scc.mavlink import commands, setpoints
from tests.test_mavlink import sent
from tests.test_vehicle import BOOT, SEED, UAV, batch_step, cc, ready  # noqa: F401 - fixture
from uav_sim.setpoint_hold import SetpointHold


def test_a_target_stamped_ahead_waits_and_what_follows_keeps_its_order(cc):
    hold = SetpointHold()
    u1 = sent(cc, setpoints.send_accel_target, UAV, 1000, 0.5, 0.0)
    mode = sent(cc, commands.send_set_mode, UAV, 5)
    u2 = sent(cc, setpoints.send_accel_target, UAV, 2000, 0.1, 0.0)
    assert hold.stamp_ms(u1) == 1000 and hold.stamp_ms(mode) is None
    assert hold.offer(u1, 900) == []                     # slot 1's target before tick (1, 0)
    assert hold.offer(mode, 900) == []                   # behind it: waits too
    assert len(hold) == 2
    assert hold.release(999) == []                       # one ms short
    assert hold.release(1000) == [u1, mode]
    assert hold.offer(u2, 1500) == [] and hold.release(None) == [u2]   # the final tick: all


def test_nothing_is_held_off_the_slots_or_when_due(cc):
    hold = SetpointHold()
    u = sent(cc, setpoints.send_accel_target, UAV, 5000, 0.5, 0.0)
    assert hold.offer(u, None) == [u]                    # flight phase: no SIL slots yet
    assert hold.offer(u, 5000) == [u]                    # due: passes at once
    assert hold.offer(b"\xfd\x00garbage", 0) == [b"\xfd\x00garbage"]   # the autopilot's to refuse


def test_a_target_that_overtakes_its_tick_moves_the_truth_as_in_order(paper_world, cc):
    """u_1 (stamped 1 s) arriving before tick (1, 0): through the hold the truth is the batch
    engine's; handed to the autopilot at once, it steers the end of slot 0 and is not."""
    z = streams.process_noise(SEED, UAV).take(3)
    u0, u1 = (0.4, -0.2), (-1.0, 0.8)
    want = batch_step(paper_world, batch_step(paper_world, np.zeros(6), u0, z[0]), u1, z[1])

    def fly(hold: SetpointHold | None) -> np.ndarray:
        v = ready(paper_world, cc)
        v.handle(sent(cc, setpoints.send_accel_target, UAV, 0, *u0), BOOT + 1)
        v.tick(0, 0.9)                                   # sub-tick (0, 9)
        early = sent(cc, setpoints.send_accel_target, UAV, 1000, *u1)
        for data in ([early] if hold is None else hold.offer(early, v.sim_ms)):
            v.handle(data, BOOT + 2)
        v.tick(1, 1.0)                                   # tick (1, 0) comes after u_1
        for data in ([] if hold is None else hold.release(v.sim_ms)):
            v.handle(data, BOOT + 2)
        v.tick(2, 2.0)
        return v.x

    assert np.array_equal(fly(SetpointHold()), want)
    assert not np.array_equal(fly(None), want)

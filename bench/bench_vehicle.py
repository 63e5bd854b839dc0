"""Per-vehicle cost of the simulated autopilot: CPU per vehicle-second and memory per vehicle.

    python bench/bench_vehicle.py [--vehicles 50] [--seconds 30] [--flavour ardupilot]
    python bench/bench_vehicle.py --lockstep [--vehicles 8] [--seconds 300] [--repeat 5]

Runs N clocked SIL vehicles in one process, as one vehicle process of the SIL hosts them
(``sil.vehicles_per_process``), armed in GUIDED/OFFBOARD with one acceleration target per 1 s
slot, polled every 20 ms (the SIL loop's pace), ticked once per slot; then N free-running
(standalone) vehicles flying a velocity target. Time is simulated (no sleeping): the figures
are the CPU the vehicle code itself costs. Reports CPU per vehicle per second of flight, the
share of one core that 500 vehicles would need, and the RSS added per vehicle (tracemalloc
and ``ru_maxrss``).

``--lockstep`` instead plays what a lockstep SIL slot asks of one vehicle on ``configs/paper.yaml``
(``sil.command_rate_hz`` sub-slots): the slot's tick, then each sub-tick (with the vehicle's
HEARTBEAT on sim time when due, as ``uav_sim.host`` sends it) followed by its signed acceleration
target, and reports the best of ``--repeat`` runs as
``lockstep vehicle N us CPU per vehicle-slot`` (the vehicle's side of ``bench/bench_sil.py``
without the processes, the bus and the radio).
"""
from __future__ import annotations

import argparse
import resource
import time
import tracemalloc

import numpy as np

from scc import flavours
from scc.bus import protocol
from scc.config import load_scenario
from scc.flavours import flavour as flavour_named
from scc.mavlink import commands, setpoints
from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID
from scc.mavlink.node import Node
from scc.mavlink.signing import key_of
from scc.world import World
from uav_sim.vehicle import SimVehicle

POLL_S = 0.02
LOCKSTEP_WALL_S = 1 / 60
"""--lockstep: wall time per slot (a lockstep run's pace): the wall-clock telemetry streams send
what they would in the SIL, not one of each per slot."""


def world_for(n: int) -> World:
    """The paper's scenario with n hovering points on a grid."""
    side = int(np.ceil(np.sqrt(n)))
    g = np.linspace(-1200, 1200, side)
    pts = [f"[{x:.1f},{y:.1f}]" for x in g for y in g][:n]
    sc = load_scenario("configs/paper.yaml", [f"geometry.hovering_points_m=[{','.join(pts)}]"])
    return World.build(sc)


def sent(cc: Node, send, *args) -> bytes:
    """What ``send(cc.mav, *args)`` sent, as one datagram."""
    send(cc.mav, *args)
    return cc.take_bytes()


def engage(vehicles: list[SimVehicle], cc: Node, flavour: str) -> None:
    """Clocked vehicles armed in the mission mode on a zero acceleration target, at slot 0."""
    fl = flavour_named(flavour)
    c = fl.command(fl.mission_mode)
    for v in vehicles:
        v.handle(sent(cc, setpoints.send_accel_target, v.sysid, 0, 0.0, 0.0), 0.0)
        v.handle(sent(cc, commands.send_arm, v.sysid, True), 0.0)
        v.handle(sent(cc, commands.send_mode_command, v.sysid, c.base_mode, c.main, c.sub), 0.0)
        v.tick(0, 0.0)
        v.process.take(0)                       # the first 4096-slot chunk is drawn lazily


def mission(vehicles: list[SimVehicle], cc: Node, flavour: str, seconds: int) -> float:
    """Clocked vehicles in the mission mode; CPU seconds of the whole run."""
    engage(vehicles, cc, flavour)
    wall = 0.0
    steps = int(1 / POLL_S)
    cpu0 = time.process_time()
    for t in range(1, seconds + 1):
        for v in vehicles:
            v.handle(sent(cc, setpoints.send_accel_target, v.sysid, v.slot_ms(t - 1), 0.1, -0.1), wall)
        for _ in range(steps):
            wall += POLL_S
            for v in vehicles:
                v.poll(wall)
        for v in vehicles:
            v.tick(t, float(t))
    return time.process_time() - cpu0


def lockstep(world: World, flavour: str, n: int, seconds: int) -> float:
    """CPU seconds of ``seconds`` lockstep slots of ``n`` signed vehicles (see the docstring)."""
    key = key_of("benchmark passphrase")
    cc = Node(CC_SYSTEM_ID, CC_COMPONENT_ID)
    cc.sign(key)
    vehicles = [SimVehicle(world, j, 2, flavour=flavour, boot_wall_s=0.0) for j in range(1, n + 1)]
    for v in vehicles:
        v.sign_with(key)
    engage(vehicles, cc, flavour)
    subs = protocol.subticks(world.scenario.sil.command_rate_hz, world.scenario.dynamics.slot_s)
    frames = [[[sent(cc, setpoints.send_accel_target, v.sysid, v.slot_ms(t), 0.1, -0.1)
                for _ in range(1, subs)] for v in vehicles] for t in range(1, seconds + 1)]
    cpu0 = time.process_time()                      # the CC's packing above is not counted
    for t, slot in enumerate(frames, start=1):
        wall = t * LOCKSTEP_WALL_S
        for v, targets in zip(vehicles, slot):
            v.tick(t, float(t))
            for sub, target in enumerate(targets, start=1):
                v.tick(t, t + sub / subs)
                v.sim_heartbeat(t + sub / subs)
                v.handle(target, wall)
    return time.process_time() - cpu0


def free_run(vehicles: list[SimVehicle], cc: Node, flavour: str, seconds: int) -> float:
    """Standalone vehicles flying a velocity target (take-off first); CPU seconds."""
    wall = 0.0
    fl = flavour_named(flavour)
    c = fl.command(fl.mission_mode)
    vel = lambda v: sent(cc, lambda mav: mav.set_position_target_local_ned_send(  # noqa: E731
        0, v.sysid, 1, 1, 0b0000_1101_1100_0111, 0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0))
    for v in vehicles:
        v.handle(vel(v), wall)
        v.handle(sent(cc, commands.send_mode_command, v.sysid, c.base_mode, c.main, c.sub), wall)
        v.handle(sent(cc, commands.send_arm, v.sysid, True), wall)
        v.handle(sent(cc, commands.send_command_long, v.sysid, 1, 22, *[0] * 6, 20.0), wall)
    cpu0 = time.process_time()
    for _ in range(int(seconds / POLL_S)):
        wall += POLL_S
        for v in vehicles:
            if round(wall / POLL_S) % 5 == 0:
                v.handle(vel(v), wall)
            v.poll(wall)
    return time.process_time() - cpu0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--seconds", type=int, default=30)
    ap.add_argument("--flavour", default="ardupilot", choices=flavours.names())
    ap.add_argument("--lockstep", action="store_true", help="the lockstep slot's cost per vehicle")
    ap.add_argument("--repeat", type=int, default=5, help="--lockstep: runs, the best reported")
    args = ap.parse_args()
    world = world_for(args.vehicles)
    if args.lockstep:
        lockstep(world, args.flavour, 1, 5)                              # warm-up
        best = min(lockstep(world, args.flavour, args.vehicles, args.seconds)
                   for _ in range(args.repeat))
        print(f"lockstep vehicle {best / (args.vehicles * args.seconds) * 1e6:.1f} us CPU per "
              f"vehicle-slot")
        return
    cc = Node(CC_SYSTEM_ID, CC_COMPONENT_ID)
    # warm-up: load the compiled step and the ZOH of the sub-step once (not per vehicle)
    mission([SimVehicle(world, 1, 2, flavour=args.flavour, boot_wall_s=0.0)], cc, args.flavour, 2)
    free_run([SimVehicle(world, 1, 2, flavour=args.flavour, clocked=False, boot_wall_s=0.0)],
             cc, args.flavour, 2)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    clocked = [SimVehicle(world, j, 2, flavour=args.flavour, boot_wall_s=0.0) for j in range(1, args.vehicles + 1)]
    heap = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    cpu = mission(clocked, cc, args.flavour, args.seconds)
    free = [SimVehicle(world, j, 2, flavour=args.flavour, clocked=False, boot_wall_s=0.0)
            for j in range(1, args.vehicles + 1)]
    cpu_free = free_run(free, cc, args.flavour, args.seconds)
    per = lambda c: c / (args.vehicles * args.seconds) * 1e3  # noqa: E731 - ms per vehicle-second
    print(f"{args.vehicles} {args.flavour} vehicles, {args.seconds} s, polled every {POLL_S * 1e3:.0f} ms")
    print(f"SIL (clocked, GUIDED/OFFBOARD, 1 target/slot): {per(cpu):.3f} ms CPU per vehicle-second"
          f" -> 500 vehicles: {per(cpu) * 500 / 1e3:.2f} cores")
    print(f"standalone (free run, velocity target, 10 Hz): {per(cpu_free):.3f} ms CPU per vehicle-second")
    print(f"memory: {heap / args.vehicles / 1024:.1f} KiB Python heap per vehicle (tracemalloc), "
          f"RSS +{(rss1 - rss0) / args.vehicles:.1f} KiB per vehicle (ru_maxrss)")


if __name__ == "__main__":
    main()

"""Per-vehicle cost of the simulated autopilot: CPU per vehicle-second and memory per vehicle.

    python bench/bench_vehicle.py [--vehicles 50] [--seconds 30] [--flavour ardupilot]

Runs N clocked SIL vehicles in one process, as one vehicle process of the SIL hosts them
(``sil.vehicles_per_process``), armed in GUIDED/OFFBOARD with one acceleration target per 1 s
slot, polled every 20 ms (the SIL loop's pace), ticked once per slot; then N free-running
(standalone) vehicles flying a velocity target. Time is simulated (no sleeping): the figures
are the CPU the vehicle code itself costs. Reports CPU per vehicle per second of flight, the
share of one core that 500 vehicles would need, and the RSS added per vehicle (tracemalloc
and ``ru_maxrss``).
"""
from __future__ import annotations

import argparse
import resource
import time
import tracemalloc

import numpy as np

from scc import flavours
from scc.config import load_scenario
from scc.flavours import flavour as flavour_named
from scc.mavlink import commands, setpoints
from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID
from scc.mavlink.node import Node
from scc.world import World
from uav_sim.vehicle import SimVehicle

POLL_S = 0.02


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


def mission(vehicles: list[SimVehicle], cc: Node, flavour: str, seconds: int) -> float:
    """Clocked vehicles in the mission mode; CPU seconds of the whole run."""
    fl = flavour_named(flavour)
    c = fl.command(fl.mission_mode)
    wall = 0.0
    for v in vehicles:
        v.handle(sent(cc, setpoints.send_accel_target, v.sysid, 0, 0.0, 0.0), wall)
        v.handle(sent(cc, commands.send_arm, v.sysid, True), wall)
        v.handle(sent(cc, commands.send_mode_command, v.sysid, c.base_mode, c.main, c.sub), wall)
        v.tick(0, 0.0)
    steps = int(1 / POLL_S)
    for v in vehicles:
        v.process.take(0)                       # the first 4096-slot chunk is drawn lazily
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
    args = ap.parse_args()
    world = world_for(args.vehicles)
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

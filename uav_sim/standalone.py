"""One free-running simulated vehicle on a MAVLink connection, with no other process.

``python -m uav_sim --uav J --mavlink udpout:HOST:PORT --realtime --config configs/paper.yaml``
(or ``udpin:0.0.0.0:PORT``, ``tcp:HOST:PORT``, ``tcpin:...``): UAV_A J of the scenario, on the
ground at its hovering point, with an ArduPilot- or PX4-flavoured autopilot
(``sil.autopilot``, or ``--autopilot``) that MAVSDK, MAVProxy and QGroundControl drive. It
runs on the wall clock (``--realtime`` is implied and accepted for symmetry with the SIL).
Prints ``uav_sim J ready`` on stderr once the connection is open; SIGTERM / Ctrl-C stop it.
"""
from __future__ import annotations

import argparse
import select
import signal
import sys
import time

from pymavlink import mavutil

from scc.config import ConfigError, load_scenario
from scc.world import World

from .vehicle import SimVehicle

POLL_S = 0.02


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m uav_sim", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, help="scenario YAML")
    ap.add_argument("--uav", required=True, type=int, help="1-based UAV_A id")
    ap.add_argument("--mavlink", required=True,
                    help="pymavlink connection: udpout:HOST:PORT, udpin:ADDR:PORT, tcp:HOST:PORT")
    ap.add_argument("--realtime", action="store_true", help="accepted; a standalone vehicle is real time")
    ap.add_argument("--seed", type=int, default=None, help="process-noise seed (default: scenario)")
    ap.add_argument("--sysid", type=int, default=None, help="MAVLink system id (default: from --uav)")
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), default=None,
                    help="autopilot flavour (default: sil.autopilot)")
    ap.add_argument("--set", action="append", default=[], metavar="dotted.key=value",
                    help="scenario override (repeatable)")
    return ap.parse_args(argv)


def _term(signum, _frame):
    raise SystemExit(128 + signum)


def run(args: argparse.Namespace) -> None:
    """Serve the vehicle until stopped."""
    sc = load_scenario(args.config, args.set)
    if not 1 <= args.uav <= sc.n_uav:
        raise ConfigError(f"--uav {args.uav}: the scenario has UAV_A 1..{sc.n_uav}")
    if args.sysid is not None and not 1 <= args.sysid <= 254:
        raise ConfigError(f"--sysid {args.sysid}: must be in 1..254")
    world = World.build(sc)
    seed = sc.seed if args.seed is None else args.seed
    vehicle = SimVehicle(world, args.uav, seed, sysid=args.sysid, flavour=args.autopilot,
                         clocked=False)
    try:
        conn = mavutil.mavlink_connection(args.mavlink, source_system=vehicle.sysid,
                                          source_component=1)
    except Exception as err:  # noqa: BLE001 - pymavlink raises many kinds
        raise ConfigError(f"--mavlink {args.mavlink}: cannot open: {err}") from None
    print(f"uav_sim {args.uav} ready", file=sys.stderr, flush=True)
    serve(vehicle, conn)


def serve(vehicle: SimVehicle, conn) -> None:
    """Pump bytes between the connection and the vehicle; poll it every POLL_S."""
    port = conn.port
    while True:
        readable = select.select([port], [], [], POLL_S)[0]
        now = time.monotonic()
        if readable:
            try:
                data = conn.recv()
            except OSError:
                data = b""
            if data:
                _write(conn, vehicle.handle(bytes(data), now))
        _write(conn, vehicle.poll(time.monotonic()))


def _write(conn, frames: list[bytes]) -> None:
    for frame in frames:
        try:
            conn.write(frame)
        except OSError:
            pass                                  # no peer yet (udpin before the first packet)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGTERM, _term)
    try:
        run(args)
    except ConfigError as err:
        print(f"uav_sim: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())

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

from scc import flavours
from scc.config import ConfigError, load_scenario
from scc.mavlink.mavconn import read_frames, socket_of, write_frames
from scc.mavlink.signing import KeyFileError, KeyRing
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
    ap.add_argument("--autopilot", choices=flavours.names(), default=None,
                    help="autopilot flavour (default: sil.autopilot)")
    ap.add_argument("--set", action="append", default=[], metavar="dotted.key=value",
                    help="scenario override (repeatable)")
    ap.add_argument("--key-file", default=None, metavar="FILE",
                    help="MAVLink 2 signing: the passphrase of UAV_A J in this key file (as a "
                         "real autopilot has a key installed); unsigned without it")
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
    if args.key_file:
        try:
            vehicle.sign_with(KeyRing.read(args.key_file, [args.uav]).key(args.uav))
        except KeyFileError as err:
            raise ConfigError(f"--key-file: {err}") from None
    try:
        conn = mavutil.mavlink_connection(args.mavlink, source_system=vehicle.sysid,
                                          source_component=1)
    except Exception as err:  # noqa: BLE001 - pymavlink raises many kinds
        raise ConfigError(f"--mavlink {args.mavlink}: cannot open: {err}") from None
    print(f"uav_sim {args.uav} ready", file=sys.stderr, flush=True)
    serve(vehicle, conn)


def serve(vehicle: SimVehicle, conn) -> None:
    """Pump frames between the connection and the vehicle; poll it every POLL_S."""
    while True:
        readable = select.select([socket_of(conn)], [], [], POLL_S)[0]
        now = time.monotonic()
        if readable:
            try:
                frames = read_frames(conn)
            except OSError:
                frames = []
            for data in frames:
                write_frames(conn, vehicle.handle(data, now))
        write_frames(conn, vehicle.poll(time.monotonic()))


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

"""`python -m uav_sim --config CFG --uav 3 [--uav 1,2,3] --connect ROUTER --seed S [--mavlink URL]`

One OS process hosting one (or several) simulated UAV_A of a SIL run (:class:`uav_sim.host.VehicleHost`):
each follows the SIL clock, publishes its truth and runs its ranging payload; its autopilot
speaks MAVLink on the vehicle's Zenoh keys or, with ``--mavlink URL``, on a real MAVLink
connection (e.g. ``udpout:127.0.0.1:14560``) that the bridge (``python -m link_emulator.bridge``)
carries into the SIL, as an external autopilot's would be; the clock still comes from the SIL,
as in PX4's SITL lockstep.

Without ``--connect`` the vehicle runs standalone (see :mod:`uav_sim.standalone`).
"""
from __future__ import annotations

import sys

from scc.mavlink.signing import KeyFileError, KeyRing
from scc.node import Context, ProcessError, freeze_heap, parser, run_main, setup

from .host import HostOptions, VehicleHost


def vehicle_ids(arg: str, n_uav: int, mavlink: str | None) -> list[int]:
    """``--uav 3`` or ``--uav 1,2,3``, checked against the scenario (one id with --mavlink)."""
    try:
        ids = [int(v) for v in arg.split(",")]
    except ValueError:
        raise ProcessError(f"--uav {arg!r}: expected ids like 3 or 1,2,3") from None
    for j in ids:
        if not 1 <= j <= n_uav:
            raise ProcessError(f"--uav {j}: the scenario has UAV_A 1..{n_uav}")
    if mavlink and len(ids) != 1:
        raise ProcessError("--mavlink serves exactly one UAV_A (give a single --uav)")
    return ids


def serve(args) -> Context:
    ctx = setup("uav_sim", args)
    ids = vehicle_ids(args.uav, ctx.world.n_uav, args.mavlink)
    ring = None
    if args.key_file:                              # MAVLink 2 signing with each vehicle's key
        try:
            ring = KeyRing.read(args.key_file, ids)
        except KeyFileError as err:
            raise ProcessError(str(err)) from None
    host = VehicleHost(ctx, HostOptions(ids, args.mavlink, args.realtime, ring, args.restarted))
    freeze_heap()
    print(f"uav_sim {ids} ready", file=sys.stderr, flush=True)
    host.run()
    return ctx


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not any(a == "--connect" or a.startswith("--connect=") for a in argv):
        from .standalone import main as standalone_main   # its own options (--autopilot, --set)
        return standalone_main(argv)
    args = parser("uav_sim", uav=True).parse_args(argv)
    return run_main("uav_sim", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())

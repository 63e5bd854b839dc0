"""`python -m cc --config CFG --connect ROUTER --seed S --out DIR [--slots N] [--realtime] [--resume]`"""
from __future__ import annotations

import sys
from pathlib import Path

from scc.mavlink.signing import KeyFileError, KeyRing
from scc.node import CC_READY, ProcessError, freeze_heap, parser, run_main, setup

from .gcs import GcsError
from .service import EXIT_VEHICLE_LOST, ControlCentre


def serve(args):
    ctx = setup("cc", args)
    freeze_heap()
    print(CC_READY, file=sys.stderr, flush=True)
    try:
        ring = (KeyRing.read(args.key_file, range(1, ctx.world.n_uav + 1))
                if args.key_file else None)
        cc = ControlCentre(ctx, Path(args.out), args.realtime, gcs=args.gcs, ring=ring,
                           resume=args.resume)
    except (GcsError, KeyFileError) as err:
        raise ProcessError(str(err)) from None
    try:
        m = cc.run(ctx.slots)
    finally:
        cc.tlog.flush()                 # a run that failed keeps its log up to the failure
    lost = m["sil"]["fleet"]["vehicles_lost"]
    if lost and not args.allow_lost:
        raise VehiclesLost(f"{lost} vehicle(s) lost during the run (see metrics.json sil.fleet)")
    return ctx


class VehiclesLost(ProcessError):
    exit_code = EXIT_VEHICLE_LOST


def main(argv: list[str] | None = None) -> int:
    ap = parser("cc", out=True, slots=True)
    ap.add_argument("--gcs", default=None, metavar="URL",
                    help="forward the fleet's telemetry to a ground station, e.g. udpout:127.0.0.1:14550")
    ap.add_argument("--allow-lost", action="store_true",
                    help=f"exit 0 even if a vehicle was lost (default: exit {EXIT_VEHICLE_LOST})")
    ap.add_argument("--resume", action="store_true",
                    help="continue the live run from the checkpoint in --out (its last complete "
                         "slot); without a checkpoint, start the run")
    args = ap.parse_args(argv)
    return run_main("cc", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())

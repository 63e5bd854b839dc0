"""`python -m cc --config CFG --connect ROUTER --seed S --out DIR [--slots N] [--realtime]`"""
from __future__ import annotations

import sys
from pathlib import Path

from scc.sil.process import parser, run_main, setup

from .service import ControlCentre


def serve(args):
    ctx = setup("cc", args)
    print("cc ready", file=sys.stderr, flush=True)
    ControlCentre(ctx, Path(args.out)).run(ctx.slots, args.realtime)
    return ctx


def main(argv: list[str] | None = None) -> int:
    args = parser("cc", out=True, slots=True).parse_args(argv)
    return run_main("cc", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())

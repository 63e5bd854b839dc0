"""Embedded Zenoh router of the SIL graph.

Run as ``python -m link_emulator.router --listen tcp/127.0.0.1:7447``. It opens
a zenoh-python session in ``router`` mode on the given endpoint(s), with
multicast scouting and gossip off, prints one ready line on stderr and blocks
until SIGTERM or SIGINT, then closes the session and exits 0.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

import zenoh

from scc.bus.session import ROUTER_READY_PREFIX as READY_PREFIX
from scc.bus.session import router_config, zenoh_reason

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m link_emulator.router",
        description="Zenoh router for the SIL processes (no scouting, listens only where told).",
    )
    parser.add_argument(
        "--listen", action="append", metavar="ENDPOINT",
        help=f"Zenoh endpoint to listen on; repeat or comma-separate for several (default {DEFAULT_LISTEN})",
    )
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="Zenoh JSON5 configuration underneath (users dictionary, access control, lease)")
    return parser.parse_args(argv)


def listen_endpoints(values: list[str] | None) -> tuple[str, ...]:
    """Flatten repeated / comma-separated ``--listen`` values."""
    raw = values or [DEFAULT_LISTEN]
    return tuple(part.strip() for value in raw for part in value.split(",") if part.strip())


def main(argv: list[str] | None = None) -> int:
    """Run the router until SIGTERM/SIGINT; return the process exit code."""
    args = _parse_args(argv)
    listen = listen_endpoints(args.listen)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            session = zenoh.open(router_config(listen, args.config))
        except (zenoh.ZError, ValueError, ConnectionError) as exc:
            print(f"zenoh router: cannot listen on {', '.join(listen)}: {zenoh_reason(exc)}", file=sys.stderr, flush=True)
            return 1
        try:
            print(f"{READY_PREFIX}{', '.join(listen)}", file=sys.stderr, flush=True)
            while not stop.wait(0.5):
                pass
        finally:
            session.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())

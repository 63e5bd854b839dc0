"""Per-frame cost of the MAVLink stack on the lockstep path, signing on.

    python bench/bench_mavlink.py [--rounds 10000] [--repeat 7]

One round is what one UAV_A costs per slot on the wire: the CC sends an acceleration target
over its Zenoh link (``setpoints.send_accel_target`` + ``MavZenoh.flush``), the autopilot's
receiver parses it, the ranging payload packs its report (``ranging.report_parts``: three parts,
five frames) and the CC's link parses the three parts. Every frame is signed and checked.
Reports the best of ``--repeat`` runs in CPU time (the machine may be shared) as
``mavlink N us/round``.
"""
from __future__ import annotations

import argparse
import time

from scc.mavlink import ids, ranging, setpoints
from scc.mavlink.node import Node, make_mav
from scc.mavlink.receive import Receiver
from scc.mavlink.signing import key_of, secure
from scc.mavlink.zenoh import MavZenoh

KEY = key_of("benchmark passphrase")


def run(rounds: int) -> float:
    """CPU seconds of ``rounds`` rounds."""
    datagrams: list[bytes] = []
    cc = MavZenoh(lambda data, att: datagrams.append(data), "zenoh:bench#1",
                  source_system=ids.CC_SYSTEM_ID, source_component=ids.CC_COMPONENT_ID)
    secure(cc.mav, KEY, 1)
    payload = Node(1, ids.SENSING_COMPONENT_ID)
    payload.sign(KEY)
    autopilot = Receiver(make_mav(1, ids.AUTOPILOT_COMPONENT_ID))
    secure(autopilot.mav, KEY)
    start, good = time.process_time(), 0
    for i in range(rounds):
        setpoints.send_accel_target(cc.mav, 1, i * 100, 0.1, -0.2)
        cc.flush()
        good += len(autopilot.feed(datagrams.pop()))
        for part in ranging.report_parts(payload.mav, i * 100, (1, 2, 3), (1500.0, 1600.0, 1700.0),
                                         (0.1, 0.2), (0.3, 0.4), 100.0):
            good += len(cc.messages(part))
    elapsed = time.process_time() - start
    if good != 6 * rounds:
        raise SystemExit(f"bench_mavlink: {good} good messages, expected {6 * rounds}")
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if args.rounds < 1 or args.repeat < 1:
        raise SystemExit("bench_mavlink: --rounds and --repeat must be >= 1")
    best = min(run(args.rounds) for _ in range(args.repeat))
    print(f"mavlink {best * 1e6 / args.rounds:.1f} us/round ({args.rounds} rounds, best of {args.repeat})")


if __name__ == "__main__":
    main()

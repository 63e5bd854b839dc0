"""`python -m link_emulator --config CFG --connect ROUTER --seed S [--slots N] [--realtime]`

The radio moves bytes by key and never parses MAVLink: commands, the entries of a bundle on
``cc/tx`` (one per vehicle link j), -> ``uav/j/rx``; telemetry ``uav/j/tx`` and the sensing
report ``uav/j/sense`` (the slot in the attachment, one part per beacon link k) -> an entry for j
of a bundle on ``cc/rx``: each part through the loss model of
:class:`~link_emulator.emulator.LinkModel` on its own link, the parts that got through forwarded
together. What is bound for the CC is bundled while more waits in the radio's queue, and sent
before anything else the CC hears from the radio (channel state, slot done, counters), so the
CC never hears of a slot's end before its reports.

Lockstep: the CC sends the rest of a slot (its sub-ticks and their setpoints) as one
:class:`~scc.bus.lockstep.SlotSteps` on ``clock``; the radio judges every datagram in it on its
own link and hands each vehicle its share (sub-ticks and datagrams, in order) as one
:class:`~scc.bus.lockstep.VehicleSteps` on ``uav/j/rx``. Only slot ticks and the final tick go
on ``clock/air``.
"""
from __future__ import annotations

import sys

from scc.node import Context, freeze_heap, parser, run_main, setup

from .radio import Radio


def serve(args) -> Context:
    ctx = setup("link_emulator", args)
    radio = Radio(ctx, args.realtime)
    freeze_heap()
    print("link_emulator ready", file=sys.stderr, flush=True)
    radio.run()
    return ctx


def main(argv: list[str] | None = None) -> int:
    args = parser("link_emulator", slots=True).parse_args(argv)
    return run_main("link_emulator", lambda: serve(args))


if __name__ == "__main__":
    sys.exit(main())

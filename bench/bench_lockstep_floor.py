"""The floor of a lockstep slot: what the mandated parts alone cost, with no model and no autopilot.

    python bench/bench_lockstep_floor.py [--vehicles 8] [--setpoints 10] [--slots 2000]
                                         [--no-mavlink] [--peers]

Starts the lockstep SIL's process graph with nothing inside it: the project's Zenoh router
(``python -m link_emulator.router``; ``--peers``: Zenoh peers in a full mesh on loopback, no
router), a CC, a radio, one process per vehicle and an evaluator, each a separate OS process on
the project's :class:`scc.bus.session.Bus`. Per slot they exchange the fewest messages a
lockstep slot of that graph can: the CC sends the slot's datagrams to the radio as one message,
the radio hands each vehicle its share as one message, each vehicle answers the radio once, the
radio returns the answers as one message (to the CC and the evaluator) and the evaluator reports
once; the CC starts the next slot when it has both (19 puts and 20 deliveries per slot; a real
lockstep slot of ``configs/paper.yaml`` makes about 42 puts and 50 deliveries).

With MAVLink (the default) the datagrams are real signed frames packed and parsed by pymavlink
through the project's stack (``scc.mavlink``): per vehicle and slot the CC's HEARTBEAT and
``--setpoints`` acceleration targets (10 Hz in sim time), each its own datagram, and the
vehicle's HEARTBEAT and LOCAL_POSITION_NED back. ``--no-mavlink`` sends bytes of the same sizes
and parses nothing: the transport alone.

Prints the rate over ``--slots`` slots after a warm-up and each process's CPU per slot (user +
system from ``/proc/PID/stat``), like ``bench/cpu_sil.py``; the whole graph's CPU per slot is
a lower bound of what any lockstep design on these parts costs on this machine.
"""
from __future__ import annotations

import argparse
import os
import queue
import random
import struct
import subprocess
import sys
import time

from cpu_sil import cpu_s          # bench/: a process's user + system CPU from /proc

_LEN = struct.Struct("<I")
_SLOT = struct.Struct("<q")
_KEY = "floor"


def _pack(blobs: list[bytes]) -> bytes:
    return b"".join(_LEN.pack(len(b)) + b for b in blobs)


def _unpack(data: bytes) -> list[bytes]:
    out, i = [], 0
    while i < len(data):
        (n,) = _LEN.unpack_from(data, i)
        out.append(bytes(data[i + 4:i + 4 + n]))
        i += 4 + n
    return out


def _bus(spec: str):
    """``"PORT"``: a client of the router on PORT; ``"LISTEN:C1,C2,..."``: a peer listening on
    LISTEN and connected to the peers on C1, C2, ... (the full mesh is made of these)."""
    import json

    import zenoh

    from scc.bus.session import Bus, ZenohEndpoint, _base_config
    if ":" not in spec:
        return Bus.connect(ZenohEndpoint(connect=(f"tcp/127.0.0.1:{spec}",)))
    listen, _, connect = spec.partition(":")
    cfg = _base_config("peer")
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{listen}"]))
    cfg.insert_json5("connect/endpoints",
                     json.dumps([f"tcp/127.0.0.1:{c}" for c in connect.split(",") if c]))
    return Bus(zenoh.open(cfg))


def _announce_until_go(bus, role: str, inbox) -> list:
    """Say ``role`` is subscribed until the CC's first message arrives; return what arrived."""
    while True:
        bus.put(f"{_KEY}/ready/{role}", role)
        try:
            return [inbox.get(timeout=0.2)]
        except queue.Empty:
            continue


class _Frames:
    """One side of one vehicle's MAVLink link (signed), or sized bytes with ``mavlink`` False."""

    def __init__(self, system: int, component: int, mavlink: bool) -> None:
        self.mavlink = mavlink
        if mavlink:
            from scc.mavlink.node import Node
            from scc.mavlink.signing import key_of
            self.node = Node(system, component)
            self.node.sign(key_of("lockstep floor"))

    def parse(self, datagram: bytes) -> int:
        return len(self.node.parse(datagram)) if self.mavlink else 1


def role_cc(port: str, n: int, setpoints: int, rounds: int, slots: int, warm: int,
            mavlink: bool) -> None:
    from scc.mavlink import heartbeat, ids, setpoints as sp
    bus = _bus(port)
    ready = bus.subscribe_queue(f"{_KEY}/ready/*")
    inbox = bus.subscribe_queue(f"{_KEY}/replies")
    bus.subscribe_queue(f"{_KEY}/eval", inbox)
    links = [_Frames(ids.CC_SYSTEM_ID, ids.CC_COMPONENT_ID, mavlink) for _ in range(n)]
    roles = {"radio", "evaluator", *(f"uav{j}" for j in range(1, n + 1))}
    while roles:
        try:
            roles.discard(ready.get(timeout=60.0).payload.decode())
        except queue.Empty:
            raise SystemExit(f"cc: {', '.join(sorted(roles))} not subscribed after 60 s")
    frames = 0
    for slot in range(warm + slots):
        if slot == warm:
            print("mark", flush=True)
        for r in range(rounds):
            share = []
            for j, link in enumerate(links, start=1):
                grams = []
                if r == 0:                                   # the HEARTBEAT in the first round
                    if mavlink:
                        heartbeat.send_gcs_heartbeat(link.node.mav)
                    grams.append(link.node.take_bytes() if mavlink else bytes(21))
                if r == rounds - 1:                          # the setpoints in the last
                    for k in range(setpoints):
                        if mavlink:
                            sp.send_accel_target(link.node.mav, j, slot * 1000 + k * 100, 0.1, -0.2)
                        grams.append(link.node.take_bytes() if mavlink else bytes(65))
                share.append(_pack(grams))
            bus.put(f"{_KEY}/steps", _SLOT.pack(slot * rounds + r) + _pack(share))
            for _ in range(2 if r == 0 else 1):             # the answers (and the evaluator's)
                try:
                    msg = inbox.get(timeout=30.0)
                except queue.Empty:
                    raise SystemExit(f"cc: no answer in slot {slot} for 30 s (a process died?)")
                if msg.key.endswith("replies"):
                    for link, gram in zip(links, _unpack(msg.payload[_SLOT.size:])):
                        frames += link.parse(gram)
    print("mark", flush=True)
    expected = (2 if mavlink else rounds) * n * (warm + slots)  # HEARTBEAT + LOCAL_POSITION_NED
    if frames != expected:
        raise SystemExit(f"cc: {frames} good frames back, expected {expected}")
    bus.close()


def role_radio(port: str, n: int) -> None:
    bus = _bus(port)
    inbox = bus.subscribe_queue(f"{_KEY}/steps")
    bus.subscribe_queue(f"{_KEY}/up/*", inbox)
    pending = _announce_until_go(bus, "radio", inbox)
    rng = random.Random(1)
    answers: dict[int, bytes] = {}
    while True:
        msg = pending.pop() if pending else inbox.get()
        if msg.key.endswith("steps"):
            head = msg.payload[:_SLOT.size]
            for j, share in enumerate(_unpack(msg.payload[_SLOT.size:]), start=1):
                kept = [g for g in _unpack(share) if rng.random() < 2.0]   # one draw per datagram
                bus.put(f"{_KEY}/uav/{j}", head + _pack(kept))
        else:
            j = int(msg.key.rsplit("/", 1)[1])
            answers[j] = msg.payload[_SLOT.size:]
            if len(answers) == n:
                bus.put(f"{_KEY}/replies", msg.payload[:_SLOT.size]
                        + _pack([answers[k] for k in range(1, n + 1)]))
                answers.clear()


def role_vehicle(port: str, j: int, rounds: int, mavlink: bool) -> None:
    from scc.mavlink import heartbeat, ids
    bus = _bus(port)
    inbox = bus.subscribe_queue(f"{_KEY}/uav/{j}")
    pending = _announce_until_go(bus, f"uav{j}", inbox)
    link = _Frames(j, ids.AUTOPILOT_COMPONENT_ID, mavlink)
    while True:
        msg = pending.pop() if pending else inbox.get()
        (seq,) = _SLOT.unpack_from(msg.payload, 0)
        slot, r = divmod(seq, rounds)
        good = sum(link.parse(g) for g in _unpack(msg.payload[_SLOT.size:]))
        if mavlink:                         # the position in the first round, the HEARTBEAT in the last
            if r == 0:
                link.node.mav.local_position_ned_send(slot * 1000, 1.0, 2.0, -30.0, 0.1, 0.2, 0.0)
            if r == rounds - 1:
                heartbeat.send_heartbeat(link.node.mav, 217, 4, 4, autopilot=3)
            reply = link.node.take_bytes()
        else:
            reply = bytes((21 + 28 + 2 * 25) // rounds)
        if good < 1:
            raise SystemExit(f"uav {j}: nothing good in slot {slot}")
        bus.put(f"{_KEY}/up/{j}", msg.payload[:_SLOT.size] + reply)


def role_evaluator(port: str, rounds: int) -> None:
    bus = _bus(port)
    inbox = bus.subscribe_queue(f"{_KEY}/replies")
    bus.subscribe_queue(f"{_KEY}/steps", inbox)      # only to know the run has started
    pending = _announce_until_go(bus, "evaluator", inbox)
    while True:
        msg = pending.pop() if pending else inbox.get()
        if msg.key.endswith("replies") and _SLOT.unpack_from(msg.payload, 0)[0] % rounds == 0:
            bus.put(f"{_KEY}/eval", msg.payload[:_SLOT.size] + bytes(64))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=8)
    ap.add_argument("--setpoints", type=int, default=10, help="per vehicle and slot")
    ap.add_argument("--slots", type=int, default=2000)
    ap.add_argument("--warm", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=1, choices=(1, 2),
                    help="bus rounds per slot (a real lockstep slot makes 2: the tick with the "
                         "sensing requests, then the rest of the slot)")
    ap.add_argument("--no-mavlink", action="store_true")
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--peers", action="store_true",
                    help="Zenoh peers in a full mesh on loopback instead of clients of a router")
    ap.add_argument("--port", help=argparse.SUPPRESS)
    ap.add_argument("--uav", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args()
    mavlink = not a.no_mavlink
    if a.role == "cc":
        return role_cc(a.port, a.vehicles, a.setpoints, a.rounds, a.slots, a.warm, mavlink)
    if a.role == "radio":
        return role_radio(a.port, a.vehicles)
    if a.role == "uav":
        return role_vehicle(a.port, a.uav, a.rounds, mavlink)
    if a.role == "evaluator":
        return role_evaluator(a.port, a.rounds)
    if a.vehicles < 1 or a.setpoints < 0 or a.slots < 1 or a.warm < 0:
        raise SystemExit("bench_lockstep_floor: --vehicles, --slots >= 1; --setpoints, --warm >= 0")
    run(a, mavlink)


def run(a: argparse.Namespace, mavlink: bool) -> None:
    from scc.sil.launch import free_port
    me = [sys.executable, os.path.abspath(__file__), "--vehicles", str(a.vehicles),
          "--setpoints", str(a.setpoints), "--rounds", str(a.rounds)] + ([] if mavlink else ["--no-mavlink"])
    roles = [("radio", ["--role", "radio"]), ("evaluator", ["--role", "evaluator"]),
             *((f"uav {j}", ["--role", "uav", "--uav", str(j)]) for j in range(1, a.vehicles + 1)),
             ("cc", ["--role", "cc", "--slots", str(a.slots), "--warm", str(a.warm)])]
    procs: dict[str, subprocess.Popen] = {}
    try:
        if a.peers:                                # each peer connects to those started before it
            ports = [str(free_port()) for _ in roles]
            specs = [f"{ports[i]}:{','.join(ports[:i])}" for i in range(len(roles))]
        else:
            port = str(free_port())
            router = subprocess.Popen([sys.executable, "-m", "link_emulator.router", "--listen",
                                       f"tcp/127.0.0.1:{port}"], stderr=subprocess.PIPE, text=True)
            procs["router"] = router
            router.stderr.readline()                                   # the router's ready line
            specs = [port] * len(roles)
        for (name, extra), spec in zip(roles, specs):
            out = subprocess.PIPE if name == "cc" else None
            procs[name] = subprocess.Popen(me + extra + ["--port", spec], stdout=out, text=True)
        cc = procs["cc"]
        cc.stdout.readline()
        t0, c0 = time.perf_counter(), {k: cpu_s(p.pid) for k, p in procs.items()}
        cc.stdout.readline()
        t1, c1 = time.perf_counter(), {k: cpu_s(p.pid) for k, p in procs.items()}
        if cc.wait(timeout=60) != 0:
            raise SystemExit("bench_lockstep_floor: the CC failed")
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
    per = {k: (c1[k] - c0[k]) * 1e3 / a.slots for k in procs}
    what = ("signed MAVLink" if mavlink else "bytes, no MAVLink") + (", peers" if a.peers else "")
    print(f"lockstep floor: {a.vehicles} vehicles, {a.setpoints} setpoints per vehicle and slot, "
          f"{a.rounds} round{'s' if a.rounds > 1 else ''} per slot "
          f"({what}): {a.slots / (t1 - t0):.1f} slots/s, load average {os.getloadavg()[0]:.1f}")
    for k, v in per.items():
        print(f"  {k:<12} {v:6.2f} ms CPU/slot")
    print(f"  {'total':<12} {sum(per.values()):6.2f} ms CPU/slot")


if __name__ == "__main__":
    main()

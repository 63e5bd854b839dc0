"""The CC's MAVLink links to its vehicles: one pymavlink connection over Zenoh per UAV_A.

Vehicles are told apart by their link (the UAV_A index j of an entry of the
:class:`~scc.bus.protocol.LinkBundle` on ``cc/tx`` and ``cc/rx``), never by their system id:
several ArduPilot SITLs all default to system id 1. What the CC sends to many vehicles at once
(a round of setpoints, a slot's sensing requests) goes out as one bundle (:meth:`VehicleLinks.
bundle`); the radio still carries each vehicle's datagram over that vehicle's own link.
With a key ring every link is signed with its vehicle's key (:mod:`scc.mavlink.signing`). The CC
is one MAVLink component (system 255, component 190), so all its links share one
sequence counter: every frame it sends, to whichever vehicle, takes the next number, and the
telemetry log it keeps of all links (``cc.tlog``) shows an unbroken sequence for it (a vehicle
sees only its share of the numbers, so it cannot measure the CC's loss from them).

Frames are sent with pymavlink: a builder gets the link's ``MAVLink`` object and calls
``mav.<message>_send(...)`` (or a sender of :mod:`scc.mavlink`), which packs into the link's
outbox; :meth:`VehicleLinks.send` then sends what the builder packed as one datagram.
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from scc.mavlink.ids import CC_COMPONENT_ID, CC_SYSTEM_ID, Mav, Message
from scc.mavlink.relay import relay
from scc.mavlink.signing import KeyRing, secure
from scc.mavlink.zenoh import MavZenoh
from scc.bus import protocol
from scc.bus.keys import Keys
from scc.bus.session import Bus

from .tlog import TlogWriter

FrameBuilder = Callable[[Mav], None]
"""Sends one or several frames with the given MAVLink object, e.g. ``lambda mav:
commands.send_arm(mav, ...)``: they end in the link's outbox, in packing order."""


def together(*builds: FrameBuilder) -> FrameBuilder:
    """One builder of the frames of ``builds``, in order: they go out as one datagram."""
    def build_all(mav: Mav) -> None:
        for build in builds:
            build(mav)
    return build_all


class VehicleLinks:
    """Links to UAV_A ``uavs`` with one shared sequence counter, every frame logged to ``tlog``."""

    def __init__(self, bus: Bus, keys: Keys, uavs: Iterable[int], tlog: TlogWriter,
                 ring: KeyRing | None = None) -> None:
        self.tlog = tlog
        self._bus, self._key = bus, keys.cc_tx()
        self.links: dict[int, MavZenoh] = {
            j: MavZenoh(lambda frames, att, j=j: self._out(j, frames, att), f"zenoh:{self._key}#{j}",
                        source_system=CC_SYSTEM_ID, source_component=CC_COMPONENT_ID)
            for j in uavs}
        if ring is not None:                       # MAVLink 2 signing, one key per vehicle
            for j, link in self.links.items():
                secure(link.mav, ring.key(j), link_id=j)
        self._seq = 0
        self._lock = threading.RLock()
        self._pending: list[tuple[int, bytes, bytes | None]] | None = None
        self._holder: int | None = None             # the thread whose bundle is open

    @property
    def seq(self) -> int:
        """The next sequence number (a resumed CC goes on from its checkpoint's)."""
        return self._seq

    @seq.setter
    def seq(self, value: int) -> None:
        self._seq = value % 256

    def __getitem__(self, j: int) -> MavZenoh:
        return self.links[j]

    def __contains__(self, j: int) -> bool:
        return j in self.links

    def __iter__(self):
        return iter(self.links)

    @contextmanager
    def bundle(self) -> Iterator[None]:
        """Everything sent in this block (by this thread: the other waits) goes out as one
        bundle at its end. Nested blocks belong to the outermost one."""
        with self._lock:
            if self._pending is not None:
                yield
                return
            self._pending, self._holder = [], threading.get_ident()
            try:
                yield
            finally:
                entries, self._pending, self._holder = self._pending, None, None
                if entries:
                    self._bus.put(self._key, protocol.LinkBundle(tuple(entries)).encode())

    @contextmanager
    def collect(self) -> Iterator[list[tuple[int, bytes, bytes | None]]]:
        """Like :meth:`bundle`, but the datagrams sent in the block are handed to the caller
        (the entries of a lockstep :class:`~scc.bus.lockstep.SlotSteps`), not published.
        Sequence numbers, signing and the log are as if they had been sent."""
        with self._lock:
            if self._pending is not None:
                raise RuntimeError("VehicleLinks.collect inside an open bundle")
            entries: list[tuple[int, bytes, bytes | None]] = []
            self._pending, self._holder = entries, threading.get_ident()
            try:
                yield entries
            finally:
                self._pending, self._holder = None, None

    def _out(self, j: int, frames: bytes, attachment: bytes | None) -> None:
        """One datagram for vehicle j: into the open bundle (this thread's), or a bundle of its
        own."""
        if self._holder == threading.get_ident():          # a round's datagrams: no new block
            self._pending.append((j, frames, attachment))
            return
        with self.bundle():
            self._pending.append((j, frames, attachment))

    def send(self, j: int, build: FrameBuilder, attachment: bytes | None = None) -> None:
        """Run ``build`` with link j's MAVLink object at the shared sequence number; send what
        it packed as one datagram (with ``attachment`` for the radio, if given) and log it."""
        link = self.links[j]
        mav = link.mav
        with self._lock:
            mav.seq = self._seq
            build(mav)
            self._seq = mav.seq
            self.tlog.write(link.flush(attachment))

    def forward(self, j: int, msg: Message) -> None:
        """A message a ground station sent, to vehicle j as that station sent it (its source
        and sequence number), signed with link j's key if the link signs; not logged (its
        sequence numbers are the station's, not the CC's)."""
        link = self.links[j]
        with self._lock:
            relay(link.mav, msg)
            link.flush()

    def receive(self, j: int, data: bytes) -> list[Message]:
        """Parse one datagram from link j (errors counted on the link), log the good frames."""
        msgs = self.links[j].messages(data)
        self.tlog.write([m.get_msgbuf() for m in msgs])
        return msgs

    def parse_errors(self) -> dict[str, int]:
        """Parse errors summed over every link, by reason."""
        out: dict[str, int] = {}
        for link in self.links.values():
            for name, n in link.counters.items():
                out[name] = out.get(name, 0) + n
        return out


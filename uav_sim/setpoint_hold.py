"""Lockstep over a MAVLink link that is not the radio's: a setpoint waits for the tick it follows.

A vehicle on ``--mavlink URL`` with the SIL clock gets its ticks on Zenoh (``clock/air``) and
its frames over the bridge: two paths. The CC sends u_t (SET_POSITION_TARGET_LOCAL_NED with
``time_boot_ms`` = t Δt, :mod:`scc.mavlink.setpoints`) as it closes slot t, which it may do
before this vehicle has played tick (t, 0) (a slot closes on the reports, and a vehicle not
scheduled sends none). Over the bridge u_t can then overtake tick (t, 0) and would steer the
last sub-slot of slot t-1: the truth leaves the batch engine's. On the radio's own link
(Zenoh) the tick and the frames travel in one FIFO and cannot be reordered.

:class:`SetpointHold` keeps a datagram holding an acceleration target stamped after the
vehicle's sim time until the vehicle's ticks reach that time; a datagram behind a held one
waits with it (the link's order is kept); everything else passes at once.
"""
from __future__ import annotations

from collections import deque

from scc.mavlink.node import make_mav
from scc.mavlink.receive import Receiver

_TARGET = "SET_POSITION_TARGET_LOCAL_NED"


class SetpointHold:
    """The datagrams of one vehicle's MAVLink link, released in order once due."""

    def __init__(self) -> None:
        # the stamps are read with pymavlink; signatures are the autopilot's to check
        self._receiver = Receiver(make_mav(255, 0))
        self._held: deque[tuple[int, bytes]] = deque()

    def stamp_ms(self, data: bytes) -> int | None:
        """The latest ``time_boot_ms`` of the acceleration targets in ``data``, None if none."""
        stamps = [m.time_boot_ms for m in self._receiver.feed(data) if m.get_type() == _TARGET]
        return max(stamps) if stamps else None

    def offer(self, data: bytes, sim_ms: int | None) -> list[bytes]:
        """``data`` arrived with the vehicle at ``sim_ms`` (None: not on the SIL slots yet,
        nothing is held); the datagrams it may have now, in order."""
        stamp = self.stamp_ms(data) if sim_ms is not None else None
        if not self._held and (stamp is None or stamp <= sim_ms):
            return [data]
        self._held.append((-1 if stamp is None else stamp, data))
        return self.release(sim_ms)

    def release(self, sim_ms: int | None) -> list[bytes]:
        """The held datagrams due with the vehicle at ``sim_ms`` (after a tick), in order;
        ``None`` (off the slots) releases all."""
        out = []
        while self._held and (sim_ms is None or self._held[0][0] <= sim_ms):
            out.append(self._held.popleft()[1])
        return out

    def __len__(self) -> int:
        return len(self._held)

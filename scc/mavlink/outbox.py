"""Where a node's frames wait for the caller to move them.

An :class:`Outbox` is the ``file`` of a pymavlink ``MAVLink`` object: ``mav.<message>_send``
packs a frame with pymavlink's own ``MAVLink.send`` (sequence number, signature, counters) and
writes it here; the caller takes what was sent (:meth:`Outbox.take`, in packing order) and moves
it over its transport, e.g. as one datagram (frames produced together go out together, as a radio
modem packs them).
"""
from __future__ import annotations


class OutboxError(TypeError):
    """A MAVLink object expected to write into an outbox writes elsewhere."""


class Outbox:
    """Frames written by a MAVLink object, one entry per frame, until taken."""

    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, frame: bytes) -> None:
        """One packed frame (pymavlink's ``MAVLink.send`` calls this)."""
        self.frames.append(frame)

    def take(self) -> list[bytes]:
        """The frames written since the last take, in order; the outbox is empty afterwards."""
        frames, self.frames = self.frames, []
        return frames

    def take_bytes(self) -> bytes:
        """Like :meth:`take`, concatenated (one datagram)."""
        frames, self.frames = self.frames, []
        return b"".join(frames)

    def __len__(self) -> int:
        return len(self.frames)

    def close(self) -> None:
        """Nothing to release (pymavlink's file protocol)."""


def outbox_of(mav) -> Outbox:
    """The outbox ``mav`` writes into; :class:`OutboxError` naming the file if it is none."""
    out = mav.file
    if not isinstance(out, Outbox):
        raise OutboxError(f"MAVLink object of ({mav.srcSystem}, {mav.srcComponent}) writes to "
                          f"{type(out).__name__}, not an Outbox; make it with scc.mavlink.node.make_mav")
    return out

"""STATUSTEXT: a vehicle says why it refused something (severity WARNING) or that its failsafe
acted (CRITICAL); sending in MAVLink 2 chunks, re-assembly, and rate limiting.

Chunks. Texts longer than 50 characters go out as MAVLink 2 chunks: a single chunk has id 0; a
chunked text uses id = (sequence number of its first frame) + 1 (unique over the sender's last
256 frames) and chunk_seq 0, 1, ...; the last chunk is shorter than 50 bytes (NUL-padded; an
empty one if the text is a multiple of 50), as the MAVLink spec requires.

Rate limiting. ArduPilot and PX4 both throttle repeated notices (``GCS_MAVLINK::send_text``
drops a repeated text from its queue; PX4's ``mavlink_log`` is rate-limited). Here each kind of notice
(a key such as ``denied_mode``) has a token bucket: a burst of :data:`BURST` notices, then one
every :data:`REFILL_S` seconds; the suppressed ones are counted by the caller.
"""
from __future__ import annotations

from dataclasses import dataclass

from .ids import Mav, Message

STATUSTEXT_CHUNK_LEN = 50
BURST = 3
REFILL_S = 5.0


def statustext_chunks(text: str) -> list[bytes]:
    """Split ASCII ``text`` into <= 50-byte chunks; the last one is shorter (NUL-terminated)."""
    try:
        raw = text.encode("ascii")
    except UnicodeEncodeError as exc:
        raise ValueError(f"STATUSTEXT must be ASCII (pymavlink decodes ASCII): {text!r}") from exc
    if len(raw) <= STATUSTEXT_CHUNK_LEN:
        return [raw]
    n = STATUSTEXT_CHUNK_LEN
    chunks = [raw[i:i + n] for i in range(0, len(raw), n)]
    if len(chunks[-1]) == n:
        chunks.append(b"")  # an empty final chunk marks the end
    return chunks


def send_statustext(mav: Mav, severity: int, text: str) -> None:
    """STATUSTEXT ``text`` with ``severity``, in chunks if it is longer than 50 characters."""
    chunks = statustext_chunks(text)
    if len(chunks) > 256:
        raise ValueError(f"STATUSTEXT too long: {len(text)} characters")
    text_id = 0 if len(chunks) == 1 else mav.seq + 1
    for seq, chunk in enumerate(chunks):
        mav.statustext_send(severity, chunk, text_id, seq)


@dataclass(frozen=True)
class StatusText:
    """A complete (re-assembled) status text."""

    system_id: int
    severity: int
    text: str


class StatusTextAssembler:
    """Re-assembles chunked STATUSTEXT messages (MAVLink 2 ``id`` / ``chunk_seq``)."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def accept(self, msg: Message) -> StatusText | None:
        """Feed one decoded message; returns the text once complete, None otherwise."""
        if msg.get_type() != "STATUSTEXT":
            return None
        sysid = msg.get_srcSystem()
        if msg.id == 0:
            return StatusText(sysid, msg.severity, msg.text)
        key = (sysid, msg.get_srcComponent(), msg.id)
        parts = self._pending.setdefault(key, {})
        parts[msg.chunk_seq] = msg.text
        if len(msg.text) == STATUSTEXT_CHUNK_LEN or len(parts) != msg.chunk_seq + 1:
            return None
        del self._pending[key]
        return StatusText(sysid, msg.severity, "".join(parts[i] for i in range(len(parts))))


class StatusTextLimiter:
    """Per key: at most ``burst`` notices at once, refilled one per ``refill_s`` of wall time."""

    def __init__(self, burst: int = BURST, refill_s: float = REFILL_S) -> None:
        self.burst, self.refill_s = burst, refill_s
        self._buckets: dict[str, tuple[float, float]] = {}    # key -> (tokens, at wall_s)

    def allow(self, key: str, wall_s: float) -> bool:
        """True (and a token taken) if a notice of ``key`` may be sent at ``wall_s``."""
        tokens, at = self._buckets.get(key, (float(self.burst), wall_s))
        tokens = min(self.burst, tokens + max(wall_s - at, 0.0) / self.refill_s)
        if tokens < 1.0:
            self._buckets[key] = (tokens, wall_s)
            return False
        self._buckets[key] = (tokens - 1.0, wall_s)
        return True

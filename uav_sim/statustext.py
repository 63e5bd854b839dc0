"""STATUSTEXT rate limiting: an autopilot says why it refused something, but not 40 times a second.

ArduPilot and PX4 both throttle repeated notices (``GCS_MAVLINK::send_text`` drops duplicates
from its queue; PX4's ``mavlink_log`` is rate-limited). Here each kind of notice (a key such
as ``denied_mode``) has a token bucket: a burst of :data:`BURST` notices, then one every
:data:`REFILL_S` seconds; the suppressed ones are counted by the caller.
"""
from __future__ import annotations

BURST = 3
REFILL_S = 5.0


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

"""STATUSTEXT rate limiting: an autopilot says why it refused something, but not 40 times a second.

ArduPilot and PX4 both throttle repeated notices (``GCS_MAVLINK::send_text`` queues drop
duplicates; PX4's ``mavlink_log`` is rate-limited). Here each kind of notice (a key such as
``denied_mode``) is sent at most once per :data:`REPEAT_S` seconds; the suppressed ones are
counted by the caller.
"""
from __future__ import annotations

REPEAT_S = 5.0


class StatusTextLimiter:
    """At most one STATUSTEXT per key every ``repeat_s`` seconds of wall time."""

    def __init__(self, repeat_s: float = REPEAT_S) -> None:
        self.repeat_s = repeat_s
        self._last: dict[str, float] = {}

    def allow(self, key: str, wall_s: float) -> bool:
        """True (and remembered) if a notice of ``key`` may be sent at ``wall_s``."""
        last = self._last.get(key)
        if last is not None and wall_s - last < self.repeat_s:
            return False
        self._last[key] = wall_s
        return True

"""When the CC's own HEARTBEAT (MAV_TYPE_GCS) goes out: once a second on each link.

MAVLink's heartbeat protocol (https://mavlink.io/en/services/heartbeat.html) has a ground
station send HEARTBEAT at 1 Hz; a receiver counts a few missed ones as a lost link (an
autopilot's GCS failsafe: ArduPilot ``FS_GCS_ENABLE`` / ``FS_GCS_TIMEOUT``, PX4
``COM_DL_LOSS_T``). The second is the receiver's: the vehicles' time is the CC's clock ``now``
(:meth:`cc.clock.SilClock.now`), so in lockstep the CC sends one HEARTBEAT per link per **sim
second** (a lockstepped SITL measures its failsafe on sim time), however fast or slow the run
goes, and in real time one per wall second. The ground station on ``--gcs`` runs on the wall
clock: its HEARTBEAT is per wall second in both modes.

The schedule is phase-locked: a link's next HEARTBEAT is due one period after the previous
one was *due*, not after it went out, so a HEARTBEAT that waits for a setpoint round to ride in
(up to 1 / ``sil.command_rate_hz``) does not lower the rate; after a gap of a whole period (a
paused CC) the schedule starts again from then, with one HEARTBEAT, not a burst.
"""
from __future__ import annotations

import threading

HEARTBEAT_PERIOD_MS = 1000
"""1 Hz (MAVLink's heartbeat protocol)."""


class HeartbeatSchedule:
    """Due times per link on one clock, in integer milliseconds (no float drift across a run's
    thousands of periods); safe to use from the setpoint thread and the main thread."""

    def __init__(self, period_ms: int = HEARTBEAT_PERIOD_MS) -> None:
        self.period_ms = period_ms
        self._due: dict[int, int] = {}
        self._lock = threading.Lock()

    def take(self, link: int, now_ms: int, late_ms: int = 0) -> bool:
        """Is link ``link``'s HEARTBEAT due at ``now_ms`` (``late_ms`` past its due time, for a
        sender that stands in for another)? If so it counts as sent and the next is scheduled."""
        with self._lock:
            due = self._due.get(link)
            if due is not None and now_ms < due + late_ms:
                return False
            late = due is None or now_ms - due >= self.period_ms
            self._due[link] = (now_ms if late else due) + self.period_ms
            return True

"""MAVLink telemetry log (.tlog), the format pymavlink's mavlogdump.py, mavloss.py and
mavflightmodes.py read: each record is a big-endian uint64 time in microseconds followed by
one MAVLink frame. The two low bits of the time are the link id (pymavlink's ``mavlogfile``
reads them as ``msg._link``); like pymavlink's own log writer, the CC writes link 0
(``usec & ~3``). Records are whole: a crash never leaves a torn frame that later readers
would have to resynchronise over. Records are gathered in memory and written with one
``write`` of whole records when FLUSH_BYTES have gathered or FLUSH_S have passed, and at every
:meth:`sync` (slot boundaries): a killed CC loses at most the last FLUSH_S of log, never the
log's validity, and a fleet of hundreds of vehicles does not cost a system call per frame."""
from __future__ import annotations

import os
import struct
import threading
import time
from pathlib import Path

_LINK_MASK = ~3
_STAMP = struct.Struct(">Q").pack
FLUSH_BYTES = 64 * 1024
FLUSH_S = 0.25


class TlogWriter:
    def __init__(self, path: Path, append: bool = False) -> None:
        self._f = open(path, "ab" if append else "wb", buffering=0)
        self._lock = threading.Lock()
        self._pending = bytearray()
        self._flushed_at = time.monotonic()

    def write(self, frames: list[bytes]) -> None:
        if not frames:
            return
        now = _STAMP(int(time.time() * 1e6) & _LINK_MASK)
        with self._lock:
            pending = self._pending
            for f in frames:
                pending += now
                pending += f
            if len(pending) >= FLUSH_BYTES or time.monotonic() - self._flushed_at >= FLUSH_S:
                self._flush()

    def _flush(self) -> None:
        if self._pending:
            self._f.write(self._pending)
            self._pending = bytearray()
        self._flushed_at = time.monotonic()

    def flush(self) -> None:
        """Write out the records gathered so far."""
        with self._lock:
            self._flush()

    def sync(self) -> None:
        """Make what was written durable (called at slot boundaries)."""
        with self._lock:
            self._flush()
            os.fsync(self._f.fileno())

    def close(self) -> None:
        with self._lock:
            self._flush()
            self._f.close()

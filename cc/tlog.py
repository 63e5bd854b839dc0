"""MAVLink telemetry log (.tlog), the format pymavlink's mavlogdump.py, mavloss.py and
mavflightmodes.py read: each record is a big-endian uint64 time in microseconds followed by
one MAVLink frame. The two low bits of the time are the link id (pymavlink's ``mavlogfile``
reads them as ``msg._link``); like pymavlink's own log writer, the CC writes link 0
(``usec & ~3``). Records are whole: a crash never leaves a torn frame that later readers
would have to resynchronise over (each write is one ``write`` of an unbuffered file)."""
from __future__ import annotations

import os
import struct
import threading
import time
from pathlib import Path

_LINK_MASK = ~3


class TlogWriter:
    def __init__(self, path: Path, append: bool = False) -> None:
        self._f = open(path, "ab" if append else "wb", buffering=0)
        self._lock = threading.Lock()

    def write(self, frames: list[bytes]) -> None:
        if not frames:
            return
        now = struct.pack(">Q", int(time.time() * 1e6) & _LINK_MASK)
        with self._lock:
            self._f.write(b"".join(now + f for f in frames))

    def sync(self) -> None:
        """Make what was written durable (called at slot boundaries)."""
        with self._lock:
            os.fsync(self._f.fileno())

    def close(self) -> None:
        with self._lock:
            self._f.close()

"""MAVLink telemetry log (.tlog): each record is a big-endian uint64 time in microseconds
followed by one MAVLink frame, the format pymavlink's mavlogdump.py reads."""
from __future__ import annotations

import struct
import time
from pathlib import Path


class TlogWriter:
    def __init__(self, path: Path) -> None:
        self._f = open(path, "ab", buffering=0)

    def write(self, frames: list[bytes]) -> None:
        now = struct.pack(">Q", int(time.time() * 1e6))
        self._f.write(b"".join(now + f for f in frames))

    def close(self) -> None:
        self._f.close()

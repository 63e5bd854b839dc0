"""SIGTERM handled like SIGINT, so that interrupted work cleans up after itself."""
from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM raises KeyboardInterrupt, as SIGINT does: the runner then
    stops its pools (finished results stay on disk) and a SIL worker stops its processes.
    Does nothing outside the main thread (signals are only delivered there)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

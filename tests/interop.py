"""A standalone vehicle process for the interoperability tests (real OS process, loopback UDP)."""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator

from tests.conftest import CONFIGS, ROOT

READY_TIMEOUT_S = 120.0


def free_udp_port() -> int:
    """A free loopback UDP port (bound once by the OS, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def standalone_vehicle(flavour: str, port: int, uav: int = 3, *extra: str) -> Iterator[subprocess.Popen]:
    """``python -m uav_sim ... --mavlink udpout:127.0.0.1:PORT`` until the block ends.

    Waits for its ready line; stops it by its PID (SIGTERM, then SIGKILL).
    """
    cmd = [sys.executable, "-m", "uav_sim", "--config", str(CONFIGS / "paper.yaml"),
           "--uav", str(uav), "--mavlink", f"udpout:127.0.0.1:{port}", "--realtime",
           "--autopilot", flavour, *extra]
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    ready = threading.Event()
    lines: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line)
            if "ready" in line:
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        if not ready.wait(READY_TIMEOUT_S):
            raise RuntimeError(f"vehicle not ready: {''.join(lines)[-2000:]}")
        yield proc
        assert proc.poll() is None, f"the vehicle died: {''.join(lines)[-2000:]}"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)

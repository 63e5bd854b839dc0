"""The one self-updating line ``scc sil`` shows on a terminal while it runs (on stderr).

It reads what a run writes anyway, so it needs no bus of its own: the CC's log
(``OUT/logs/cc.log``: :data:`scc.node.CC_READY`, then its flight-phase reports,
:func:`scc.node.flight_report`, and the supervisor's restart notes) and ``OUT/slots.jsonl`` (one
line per finished slot, :mod:`cc.recorder`). The launcher adds what only it knows (compiling,
starting the processes) with :meth:`RunProgress.phase`. The line shows the phase, then
"slot k of N" with the elapsed time and an estimate of the time left (from the slot rate seen so
far). On anything but a terminal (``isatty`` false: CI logs, pipes) or with ``--json`` it writes
nothing at all.
"""
from __future__ import annotations

import shutil
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from scc.node import CC_READY, read_flight_report

POLL_S = 0.25
"""How often the line is redrawn."""
SUPERVISOR_NOTE = "--- supervisor: "
"""How the supervisor's notes in a log begin (a restart, :mod:`scc.sil.supervisor`)."""


def hms(seconds: float) -> str:
    """m:ss, or h:mm:ss from an hour (the progress displays of scc sil and scc reproduce)."""
    seconds = max(0, int(round(seconds)))
    m, s = divmod(seconds, 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class _Tail:
    """The complete lines appended to a file since the last read (a file that shrank, as
    slots.jsonl does when the CC resumes from its checkpoint, is read again from its start).
    ``skip_existing``: what the file holds already is not news (a log the supervisor appends
    to, which may hold an earlier attempt's lines)."""

    def __init__(self, path: Path, skip_existing: bool = False) -> None:
        self.path, self.offset, self.partial = path, 0, b""
        self.restarted = False
        if skip_existing:
            try:
                self.offset = path.stat().st_size
            except OSError:
                pass

    def lines(self) -> list[bytes]:
        try:
            size = self.path.stat().st_size
            self.restarted = size < self.offset
            if self.restarted:
                self.offset, self.partial = 0, b""
            with self.path.open("rb") as fh:
                fh.seek(self.offset)
                data = fh.read(size - self.offset)
        except OSError:                          # not there yet
            return []
        self.offset += len(data)
        *lines, self.partial = (self.partial + data).split(b"\n")
        return lines


class RunProgress:
    """The progress line of the run in ``out_dir`` of ``slots`` slots.

    ``stream`` (default stderr) and ``tty`` (default ``stream.isatty()``) decide where and
    whether it is written; ``clock`` is the wall clock (a test injects one), ``width`` the
    line's width (default: the terminal's). :meth:`poll` reads the files and redraws once;
    :meth:`start` / :meth:`stop` (or ``with``) do it every :data:`POLL_S` in a thread.
    """

    def __init__(self, out_dir: Path | str, slots: int, label: str = "", *,
                 stream: TextIO | None = None, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic, width: int | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)() if tty is None else tty)
        self.slots, self.label, self.clock, self.width = slots, label, clock, width
        out_dir = Path(out_dir)
        self._slots = _Tail(out_dir / "slots.jsonl")
        self._log = _Tail(out_dir / "logs" / "cc.log", skip_existing=True)
        self.t0 = clock()
        self.done = 0                              # slots finished
        self._first: tuple[float, int] | None = None   # (time, slots done) when slots began
        self._phase, self._processes, self._started = "starting", 0, 0
        self._flight: tuple[int, int, str] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._shown = False

    # ---- what the run says -----------------------------------------------------------------
    def phase(self, text: str, processes: int = 0) -> None:
        """What the launcher is doing (shown until the CC reports); with ``processes``, how
        many of them are started (:meth:`started`)."""
        self._phase, self._processes = text, processes

    def started(self) -> None:
        """One more process of the graph is started (the supervisor's ``on_spawn``)."""
        self._started += 1

    def starting(self, processes: int):
        """The supervisor's ``on_spawn`` for a graph of ``processes``: the first call shows
        the phase "starting the processes" (until then the kernels load), each counts one."""
        def on_spawn() -> None:
            if self._started == 0:
                self.phase("starting the processes", processes)
            self.started()
        return on_spawn

    def read(self) -> None:
        """Take in what the CC's log and slots.jsonl gained since the last read."""
        for raw in self._log.lines():
            line = raw.decode("utf-8", "replace").strip()
            report = read_flight_report(line)
            if report is not None:
                self._flight = report
            elif line == CC_READY:
                self.phase("connecting to the vehicles")
            elif line.startswith(SUPERVISOR_NOTE):
                self.phase(line[len(SUPERVISOR_NOTE):])
        lines = self._slots.lines()
        if self._slots.restarted:
            self.done, self._first = 0, None
        self.done += len(lines)
        if self.done and self._first is None:
            self._first = (self.clock(), self.done)

    def eta_s(self) -> float | None:
        """Time left at the slot rate seen since the first slot (None before it is known)."""
        if self._first is None or self.done <= self._first[1]:
            return None
        t1, k1 = self._first
        rate = (self.done - k1) / max(self.clock() - t1, 1e-9)
        return max(0, self.slots - self.done) / rate

    def line(self) -> str:
        """The line as it stands."""
        elapsed = f"elapsed {hms(self.clock() - self.t0)}"
        if self.done >= self.slots:
            what = f"slot {self.done} of {self.slots}, finishing; {elapsed}"
        elif self.done:
            eta = self.eta_s()
            what = (f"slot {self.done} of {self.slots}; {elapsed}, "
                    + ("left --" if eta is None else f"left ~{hms(eta)}"))
        elif self._flight is not None:
            ready, total, waiting = self._flight
            what = (f"flight phase: vehicles ready {ready} of {total}"
                    + (f", waiting for {waiting}" if waiting else "") + f"; {elapsed}")
        elif self._processes:
            what = f"{self._phase}: {self._started} of {self._processes}; {elapsed}"
        else:
            what = f"{self._phase}; {elapsed}"
        text = f"scc sil {self.label}: {what}" if self.label else f"scc sil: {what}"
        width = self.width or shutil.get_terminal_size((100, 24)).columns - 1
        return text if len(text) <= width else text[:max(width - 1, 0)] + "…"

    # ---- drawing ---------------------------------------------------------------------------
    def poll(self) -> None:
        """Read, then redraw the line (nothing at all when not enabled)."""
        if not self.enabled:
            return
        self.read()
        self.stream.write("\r" + self.line() + "\x1b[K")
        self.stream.flush()
        self._shown = True

    def _loop(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self.poll()
            except Exception:  # noqa: BLE001 - a display never stops a run
                pass

    def start(self) -> "RunProgress":
        if self.enabled and self._thread is None:
            self.poll()
            self._thread = threading.Thread(target=self._loop, name="progress", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop redrawing and clear the line (the run's own output follows on a clean line)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        if self._shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self._shown = False

    def __enter__(self) -> "RunProgress":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

"""The supervisor's side of the fork server (:mod:`scc.sil.forkserver`): start it, have it fork
a service, signal a service's process group, learn how each service ended.

A :class:`ForkedProcess` answers what the supervisor asks of a ``subprocess.Popen`` (``pid``,
``returncode``, ``poll``, ``wait``); its process group is signalled through the server, which
is its parent and so knows it is not yet reaped (a PID it signals cannot have been reused).
"""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Mapping, Sequence

from .lifeline import die_with_parent

SERVER_MODULE = "scc.sil.forkserver"
KILLED = -9
"""The returncode given to services the server could no longer report on (it died: they got
SIGKILL by their lifeline)."""


class ForkServerError(RuntimeError):
    """The fork server did not start, or died: `what` happened, `log_path` is its log."""

    def __init__(self, what: str, log_path: Path) -> None:
        self.what, self.log_path = what, log_path
        super().__init__(f"sil: the fork server {what} (see {log_path})")


@dataclass
class ForkedProcess:
    """A service forked by the server (the supervisor's view of it)."""

    pid: int
    server: "ForkServer" = field(repr=False)
    returncode: int | None = None
    _done: threading.Event = field(default_factory=threading.Event, repr=False)

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if not self._done.wait(timeout):
            raise subprocess.TimeoutExpired([str(self.pid)], timeout or 0.0)
        assert self.returncode is not None
        return self.returncode

    def signal_group(self, sig: int) -> None:
        """Signal the service's process group (through the server; nothing once it ended)."""
        if self.returncode is None:
            self.server.request(signal=self.pid, sig=int(sig))

    def ended(self, code: int) -> None:
        self.returncode = code
        self._done.set()


def module_of(argv: Sequence[str]) -> str | None:
    """MODULE if `argv` is ``python -m MODULE ...`` of this interpreter, else None."""
    return argv[2] if len(argv) >= 3 and argv[0] == sys.executable and argv[1] == "-m" else None


def modules_of(argvs: Sequence[Sequence[str]]) -> list[str]:
    """The modules of the ``python -m MODULE`` command lines of this interpreter, in order."""
    found: list[str] = []
    for module in map(module_of, argvs):
        if module is not None and module not in found:
            found.append(module)
    return found


class ForkServer:
    """A running fork server (see the module docstring). :meth:`start` it, :meth:`spawn`
    services, :meth:`close` it once every service it forked has ended."""

    def __init__(self, proc: subprocess.Popen, requests: int, replies: int, modules: list[str],
                 log_path: Path) -> None:
        self.proc, self.modules, self.log_path = proc, modules, log_path
        self._requests = requests
        self._replies = os.fdopen(replies, "rb")
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._children: dict[int, ForkedProcess] = {}
        self._early: dict[int, int] = {}             # exits read before their spawn reply
        self._spawned: dict[int, dict] = {}
        self._next = 0
        self.ready: dict | None = None
        self.dead = False
        self._reader = threading.Thread(target=self._read, name="forkserver-replies", daemon=True)
        self._reader.start()

    @classmethod
    def start(cls, config: str, modules: Sequence[str], env: Mapping[str, str], log_path: Path,
              timeout_s: float = 600.0) -> "ForkServer":
        """Start the server for `modules` warmed up on scenario `config`, with the services'
        environment `env`; wait (at most `timeout_s`: a cold cache compiles) until it is ready."""
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        argv = [sys.executable, "-m", SERVER_MODULE, "--config", str(config),
                "--preload", ",".join(modules), "--requests", str(req_r), "--replies", str(rep_w)]
        with open(log_path, "ab") as log:
            proc = subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                env=dict(env), pass_fds=(req_r, rep_w), start_new_session=True,
                preexec_fn=functools.partial(die_with_parent, os.getpid()))
        os.close(req_r)
        os.close(rep_w)
        server = cls(proc, req_w, rep_r, list(modules), Path(log_path))
        try:
            server._await_ready(timeout_s)
        except BaseException:            # not ready, or interrupted (Ctrl-C) while it loads
            server.close()
            raise
        return server

    def _await_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self.ready is None and not self.dead and time.monotonic() < deadline:
                self._cond.wait(0.1)
        if self.ready is None:
            raise ForkServerError("did not start" if not self.dead else "exited before it was ready",
                                  self.log_path)

    def _read(self) -> None:
        for line in self._replies:
            msg = json.loads(line)
            with self._cond:
                if "exit" in msg:
                    child = self._children.get(msg["exit"])
                    if child is None:
                        self._early[msg["exit"]] = msg["code"]
                    else:
                        child.ended(msg["code"])
                elif "ready" in msg:
                    self.ready = msg
                else:
                    self._spawned[msg.get("spawned", msg.get("failed"))] = msg
                self._cond.notify_all()
        with self._cond:
            self.dead = True
            for child in self._children.values():
                if child.returncode is None:
                    child.ended(KILLED)
            self._cond.notify_all()

    def request(self, **msg) -> None:
        data = (json.dumps(msg) + "\n").encode()
        try:
            while data:
                data = data[os.write(self._requests, data):]
        except (BrokenPipeError, OSError) as err:
            raise ForkServerError(f"cannot be reached ({err})", self.log_path) from None

    def can_fork(self, argv: Sequence[str]) -> bool:
        return not self.dead and module_of(argv) in self.modules

    def spawn(self, argv: Sequence[str], log_path: Path) -> ForkedProcess:
        """Fork the service `argv` (``python -m MODULE ...``), logging to `log_path`."""
        with self._cond:
            ident = self._next
            self._next += 1
        with open(log_path, "ab"):           # the log exists once the service is started, as
            pass                             # with an exec'd one
        self.request(spawn=ident, argv=list(argv), log=str(log_path))
        with self._cond:
            while ident not in self._spawned and not self.dead:
                self._cond.wait(0.5)
            msg = self._spawned.pop(ident, None)
            if msg is None:
                raise ForkServerError("died", self.log_path)
            if "failed" in msg:
                raise OSError(f"{' '.join(argv)}: {msg['error']}")
            child = ForkedProcess(msg["pid"], self)
            self._children[child.pid] = child
            if child.pid in self._early:
                child.ended(self._early.pop(child.pid))
            return child

    def close(self, timeout_s: float = 5.0) -> None:
        """Close the requests (the server kills what is left and exits) and reap the server."""
        try:
            os.close(self._requests)
        except OSError:
            pass
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout_s)

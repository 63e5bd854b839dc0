"""Supervision of the SIL processes started by ``scc sil``.

Each :class:`Service` runs as its own OS process in its own process group (so a
Ctrl-C on the terminal reaches only the supervisor, which then stops the
children in order), with stdout and stderr written to ``<log_dir>/<name>.log``.
:meth:`Supervisor.wait` watches the main service (the control centre) and turns
the early death of any other process into one clear :class:`ChildDied` error.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from .fork_client import ForkedProcess, ForkServer, ForkServerError, modules_of
from .lifeline import die_with_parent

POLL_S = 0.02
"""Polling period of the supervision loops."""

TAIL_LINES = 20
"""How many trailing log lines a :class:`ChildDied` carries."""


@dataclass(frozen=True)
class Service:
    """One process of the SIL graph.

    Attributes:
        name: unique name, also the log file stem (``uav-3`` -> ``uav-3.log``).
        argv: the command line; ``argv[0]`` is the executable.
        ready_line: text that a line of the process' output contains once it is
            ready; :meth:`Supervisor.start` waits for it before starting the
            next service. ``None`` starts the next one immediately.
        persistent: the service must outlive the main one (the router); it
            exiting at all, even with code 0, is reported as :class:`ChildDied`.
            Other services may exit with code 0 before the main one (e.g. after
            the final tick).
        uavs: the UAV_A the service speaks for (vehicles, bridges, payloads): what its
            credentials let it publish.
        restart_args: ``None``: a crash ends the run; otherwise the supervisor (when it allows
            restarts) starts the service again after a crash, with these arguments appended
            (the CC's ``--resume``). A crash is a death by a signal or exit code 1; codes 2
            (bad input) and 3 (vehicles lost) are results, not crashes.
    """

    name: str
    argv: tuple[str, ...]
    ready_line: str | None = None
    persistent: bool = False
    uavs: tuple[int, ...] = ()
    restart_args: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or self.name in (".", ".."):
            raise ValueError(f"invalid service name {self.name!r}")
        if not self.argv:
            raise ValueError(f"service {self.name!r} has an empty argv")


def _describe_code(returncode: int) -> str:
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with code {returncode}"


class SupervisorError(RuntimeError):
    """Base class of the errors raised by :class:`Supervisor`."""


class ChildDied(SupervisorError):
    """A supervised process ended when it should not have.

    Attributes:
        name: service name.
        returncode: its exit code (negative: killed by that signal).
        last_log_lines: the last non-empty lines of its log.
        log_path: its log file.
    """

    def __init__(self, name: str, returncode: int, last_log_lines: Sequence[str] = (),
                 log_path: Path | None = None) -> None:
        self.name = name
        self.returncode = returncode
        self.last_log_lines = tuple(last_log_lines)
        self.log_path = log_path
        where = f" (see {log_path})" if log_path is not None else ""
        last = f": {self.last_log_lines[-1]}" if self.last_log_lines else ""
        super().__init__(f"sil: process '{name}' {_describe_code(returncode)}{where}{last}")


class NotReady(SupervisorError):
    """A service did not print its ready line in time."""

    def __init__(self, name: str, ready_line: str, timeout_s: float, log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        super().__init__(
            f"sil: process '{name}' did not print {ready_line!r} within {timeout_s:g} s (see {log_path})")


class Interrupted(KeyboardInterrupt):
    """Raised by :meth:`Supervisor.wait` after a SIGINT/SIGTERM, once every child is stopped.

    Attributes:
        signum: the signal received.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"sil: interrupted by {signal.Signals(signum).name}, all processes stopped")


class _Signalled(Exception):
    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signum)


def _tail(path: Path, n: int = TAIL_LINES, max_bytes: int = 65536) -> tuple[str, ...]:
    """The last ``n`` non-empty lines of ``path`` (empty if unreadable)."""
    try:
        with path.open("rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - max_bytes))
            data = fh.read()
    except OSError:
        return ()
    lines = [ln.rstrip() for ln in data.decode("utf-8", errors="replace").splitlines()]
    return tuple(ln for ln in lines if ln.strip())[-n:]


def _fork_failure(err: ForkServerError) -> SupervisorError:
    """The fork server's failure in one line, with the last line of its log."""
    last = _tail(err.log_path, 1)
    return SupervisorError(f"{err}: {last[0]}" if last else str(err))


@dataclass
class _Child:
    service: Service
    proc: subprocess.Popen[bytes] | ForkedProcess
    log_path: Path

    def died(self) -> ChildDied:
        assert self.proc.returncode is not None
        return ChildDied(self.service.name, self.proc.returncode, _tail(self.log_path), self.log_path)


class Supervisor:
    """Start, watch and stop the SIL processes.

    Use as a context manager (leaving it calls :meth:`stop`) or call
    :meth:`stop` in a ``finally``.

    Args:
        grace_s: default time between SIGTERM and SIGKILL in :meth:`stop`
            (also used when a signal interrupts :meth:`wait` or a start fails).
        fork_config: a scenario file: the services that run a module of this interpreter
            (``python -m MODULE``) are forked from a fork server that loaded their code and
            the scenario's kernels once (:mod:`scc.sil.forkserver`, its log
            ``<log_dir>/forkserver.log``); None: every service is its own ``exec``.
    """

    def __init__(self, grace_s: float = 3.0, max_restarts: int = 0,
                 on_restart: Callable[[str, int, int], None] | None = None,
                 fork_config: str | None = None) -> None:
        """``max_restarts``: how often each restartable service may be started again after a
        crash (0: never); ``on_restart(name, returncode, n)`` is called after the n-th restart."""
        self.fork_config = fork_config
        self._forks: ForkServer | None = None
        self.grace_s = grace_s
        self.max_restarts = max_restarts
        self.on_restart = on_restart
        self.restarts: dict[str, int] = {}
        self._children: dict[str, _Child] = {}
        self._lock = threading.Lock()
        self._env: dict[str, str] = {}

    # --- starting ----------------------------------------------------------
    def start(self, services: Iterable[Service], env: Mapping[str, str] | None = None,
              log_dir: Path | str | None = None, *, ready_timeout_s: float = 30.0,
              on_spawn: Callable[[], None] | None = None) -> None:
        """Start ``services`` in order, each in its own process group.

        ``log_dir`` (required) receives one ``<name>.log`` per service, holding
        its stdout and stderr.

        ``on_spawn`` is called after each service is spawned (e.g. to record the PIDs).
        ``env`` is added on top of the supervisor's environment (and
        ``PYTHONUNBUFFERED=1``, so that logs are written as they happen).
        If a service has a ``ready_line``, waits for it (at most
        ``ready_timeout_s``) before starting the next one. On any failure the
        services already started are stopped before the error propagates.

        Raises:
            ChildDied: a service exited while the graph was being started.
            NotReady: a ready line did not appear in time.
            OSError: a command could not be executed.
        """
        if log_dir is None:
            raise TypeError("Supervisor.start() needs a log_dir")
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        child_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self._env = child_env
        services = list(services)
        try:
            self._start_forks(services, child_env, log_dir)
            for service in services:
                with self._lock:
                    if service.name in self._children:
                        raise ValueError(f"service {service.name!r} started twice")
                child = self._spawn(service, child_env, log_dir / f"{service.name}.log")
                if on_spawn is not None:
                    on_spawn()
                if service.ready_line is not None:
                    self._wait_ready(child, service.ready_line, ready_timeout_s)
                self._check_others(main=None)
        except BaseException:
            self.stop()
            raise

    def _start_forks(self, services: list[Service], env: dict[str, str], log_dir: Path) -> None:
        modules = modules_of([s.argv for s in services])
        if self.fork_config is None or self._forks is not None or not modules:
            return
        try:
            self._forks = ForkServer.start(self.fork_config, modules, env, log_dir / "forkserver.log")
        except ForkServerError as err:
            raise _fork_failure(err) from None

    def _spawn(self, service: Service, env: dict[str, str], log_path: Path) -> _Child:
        if self._forks is not None and self._forks.can_fork(service.argv):
            try:
                return self._register(_Child(service, self._forks.spawn(service.argv, log_path), log_path))
            except ForkServerError as err:
                raise _fork_failure(err) from None
        log: IO[bytes] = log_path.open("ab")
        try:
            proc = subprocess.Popen(
                list(service.argv), stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                env=env, start_new_session=True, close_fds=True, preexec_fn=functools.partial(die_with_parent, os.getpid()),
            )
        finally:
            log.close()
        return self._register(_Child(service, proc, log_path))

    def _register(self, child: _Child) -> _Child:
        with self._lock:
            self._children[child.service.name] = child
        return child

    def _wait_ready(self, child: _Child, ready_line: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        offset = 0
        pending = b""
        needle = ready_line.encode("utf-8")
        while True:
            try:
                with child.log_path.open("rb") as fh:
                    fh.seek(offset)
                    chunk = fh.read()
            except OSError:
                chunk = b""
            offset += len(chunk)
            pending += chunk
            *lines, pending = pending.split(b"\n")
            if any(needle in ln for ln in lines) or needle in pending:
                return
            if child.proc.poll() is not None:
                raise child.died()
            if time.monotonic() >= deadline:
                raise NotReady(child.service.name, ready_line, timeout_s, child.log_path)
            time.sleep(POLL_S)

    # --- watching ----------------------------------------------------------
    def _check_others(self, main: str | None) -> None:
        """Raise :class:`ChildDied` for the first non-main child that died."""
        with self._lock:
            children = list(self._children.values())
        for child in children:
            if child.service.name == main:
                continue
            code = child.proc.poll()
            if code is None:
                continue
            if (code != 0 or child.service.persistent) and not self._restart(child):
                raise child.died()

    def _restart(self, child: _Child) -> bool:
        """Start a crashed restartable service again (see :attr:`Service.restart_args`)."""
        s, code = child.service, child.proc.returncode
        n = self.restarts.get(s.name, 0)
        if s.restart_args is None or n >= self.max_restarts or not (code < 0 or code == 1):
            return False
        self.restarts[s.name] = n + 1
        with child.log_path.open("ab") as log:
            log.write(f"--- supervisor: {s.name} {_describe_code(code)}; restart {n + 1} of "
                      f"{self.max_restarts}\n".encode())
        args = s.restart_args
        argv = s.argv if not args or s.argv[-len(args):] == args else (*s.argv, *args)
        self._spawn(replace(s, argv=argv), self._env, child.log_path)
        if self.on_restart is not None:
            self.on_restart(s.name, code, n + 1)
        return True

    def wait(self, main: str, timeout_s: float | None = None) -> int:
        """Wait for service ``main`` to exit and return its exit code.

        While waiting, SIGINT and SIGTERM (when called from the main thread)
        stop every child and then raise :class:`Interrupted` (a
        ``KeyboardInterrupt``).

        Raises:
            ChildDied: another service died first (non-zero exit, a signal, or
                any exit of a persistent service). The others keep running;
                call :meth:`stop`.
            TimeoutError: ``main`` still runs after ``timeout_s``.
            KeyError: no service is called ``main``.
        """
        with self._lock:
            target = self._children[main]
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with _SignalGuard() as guard:
            try:
                while True:
                    code = target.proc.poll()
                    if code is not None:
                        if code != 0 and self._restart(target):
                            with self._lock:
                                target = self._children[main]
                            continue
                        return code
                    self._check_others(main)
                    if deadline is not None and time.monotonic() >= deadline:
                        raise TimeoutError(f"sil: process '{main}' still running after {timeout_s:g} s")
                    time.sleep(POLL_S)
            except _Signalled as sig:
                guard.ignore()
                self.stop()
                raise Interrupted(sig.signum) from None

    def drain(self, timeout_s: float) -> dict[str, int | None]:
        """Give the non-persistent services ``timeout_s`` to exit on their own.

        Returns every service's exit code (``None``: still running). Does not
        stop anything; call :meth:`stop` afterwards.
        """
        deadline = time.monotonic() + timeout_s
        with self._lock:
            children = list(self._children.values())
        while time.monotonic() < deadline:
            if all(c.proc.poll() is not None for c in children if not c.service.persistent):
                break
            time.sleep(POLL_S)
        return {c.service.name: c.proc.poll() for c in children}

    # --- inspection --------------------------------------------------------
    def names(self) -> list[str]:
        """Names of all started services, in start order."""
        with self._lock:
            return list(self._children)

    def alive(self) -> list[str]:
        """Names of the services still running."""
        with self._lock:
            children = list(self._children.values())
        return [c.service.name for c in children if c.proc.poll() is None]

    def returncode(self, name: str) -> int | None:
        """Exit code of service ``name`` (``None`` while it runs)."""
        with self._lock:
            child = self._children[name]
        return child.proc.poll()

    def pid(self, name: str) -> int:
        """OS process id of service ``name``."""
        with self._lock:
            return self._children[name].proc.pid

    def log_path(self, name: str) -> Path:
        """Log file of service ``name``."""
        with self._lock:
            return self._children[name].log_path

    # --- stopping ----------------------------------------------------------
    @staticmethod
    def _signal_group(child: _Child, sig: int) -> None:
        if child.proc.poll() is not None:
            return
        if isinstance(child.proc, ForkedProcess):
            try:
                child.proc.signal_group(sig)
            except ForkServerError:      # the server is gone: its children went with it
                pass
            return
        try:
            os.killpg(child.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, grace_s: float | None = None) -> None:
        """Stop every living child: SIGTERM, then SIGKILL after ``grace_s``.

        ``grace_s`` defaults to the supervisor's ``grace_s`` (3 s).
        Signals go to each child's whole process group, in reverse start order
        (the router last). Every child is reaped. Idempotent.
        """
        grace = self.grace_s if grace_s is None else grace_s
        with self._lock:
            children = list(self._children.values())[::-1]
        for child in children:
            self._signal_group(child, signal.SIGTERM)
        deadline = time.monotonic() + grace
        while any(c.proc.poll() is None for c in children) and time.monotonic() < deadline:
            time.sleep(POLL_S)
        for child in children:
            self._signal_group(child, signal.SIGKILL)
        for child in children:
            child.proc.wait()
        if self._forks is not None:
            self._forks.close()
            self._forks = None

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


class _SignalGuard:
    """Turns SIGINT/SIGTERM into :class:`_Signalled` while active (main thread only)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self._previous: dict[int, Any] = {}
        self._ignoring = False

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if not self._ignoring:
            self._ignoring = True
            raise _Signalled(signum)

    def ignore(self) -> None:
        """Swallow further signals (while cleaning up)."""
        self._ignoring = True

    def __enter__(self) -> _SignalGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

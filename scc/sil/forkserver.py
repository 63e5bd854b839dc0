"""The fork server: one interpreter that has imported the SIL services' code and loaded the
compiled kernels once, and forks every service of a run from itself.

Started by the supervisor (:class:`scc.sil.fork_client.ForkServer`) as

    python -m scc.sil.forkserver --config CFG --preload cc,uav_sim,... --requests FD --replies FD

it imports what ``python -m MODULE`` of each preloaded module imports, calls every per-slot
role function once on the scenario's world (:func:`scc.node.warm_up`), and then serves one JSON
line per request on ``--requests``:

* ``{"spawn": ID, "argv": [PYTHON, "-m", MODULE, ARG...], "log": PATH}``: forks a child that
  becomes ``python -m MODULE ARG...`` in its own session and process group, its stdout and
  stderr appended to PATH, stdin from /dev/null, its command line shown as ARGV (``ps``,
  ``/proc/PID/cmdline``); replies ``{"spawned": ID, "pid": PID}`` or ``{"failed": ID, "error":
  ...}``;
* ``{"signal": PID, "sig": N}``: sends signal N to the process group of its child PID, only
  while that child is not reaped (its PID cannot have been reused).

Every child's end is replied as ``{"exit": PID, "code": CODE}``, CODE as subprocess.Popen's
returncode (negative: killed by that signal). The first reply is ``{"ready": PID, "s":
SECONDS}``. When ``--requests`` closes the server kills what is left of its children and
exits. Each child is a separate OS process that shares nothing with its siblings after the
fork but the read-only pages of the code they all loaded: a SIL run's dozen processes then cost
one interpreter's start-up (about 1.2 s of CPU each before) instead of a dozen.
"""
from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import json
import os
import random
import runpy
import select
import signal
import sys
import time
from dataclasses import dataclass

from .lifeline import die_with_parent


@dataclass(frozen=True)
class Become:
    """What a forked child turns into: ``python -m argv[2] argv[3:]``, logging to `log`."""

    argv: tuple[str, ...]
    log: str
    server: int
    inherited: tuple[int, ...]


def preload(module: str) -> None:
    """Import what ``python -m module`` imports, without running it: a package's
    ``__main__`` (or the module itself) is imported and then forgotten, so that the child's
    ``runpy`` runs it afresh as ``__main__`` (the modules it imported stay loaded)."""
    spec = importlib.util.find_spec(module)
    if spec is None:
        raise ImportError(f"no module named {module!r}")
    entry = f"{module}.__main__" if spec.submodule_search_locations is not None else module
    importlib.import_module(entry)
    del sys.modules[entry]


def warm(config: str) -> None:
    """Load every compiled kernel the services call (the children inherit them loaded)."""
    from scc.config import load_scenario
    from scc.node import warm_up
    from scc.world import World
    warm_up(World.build(load_scenario(config)))


class Server:
    """The serving loop: requests in, forks, children reaped, replies out."""

    def __init__(self, requests: int, replies: int) -> None:
        self.requests, self.replies = requests, replies
        self.live: set[int] = set()
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_w, False)
        os.set_blocking(self.wake_r, False)
        signal.signal(signal.SIGCHLD, lambda *_: None)   # a handler, so the wake-up fd fires
        signal.set_wakeup_fd(self.wake_w)
        self.pending = b""

    def reply(self, **msg) -> None:
        data = (json.dumps(msg) + "\n").encode()
        while data:
            data = data[os.write(self.replies, data):]

    def serve(self) -> Become | None:
        """Serve until the requests close (None), or return, in a forked child, what it becomes."""
        while True:
            ready, _, _ = select.select([self.requests, self.wake_r], [], [])
            if self.wake_r in ready:
                try:
                    os.read(self.wake_r, 4096)
                except BlockingIOError:
                    pass
            self.reap(block=False)
            if self.requests not in ready:
                continue
            data = os.read(self.requests, 65536)
            if not data:
                self.shut_down()
                return None
            self.pending += data
            *lines, self.pending = self.pending.split(b"\n")
            for line in lines:
                child = self.handle(json.loads(line))
                if child is not None:
                    return child

    def handle(self, req: dict) -> Become | None:
        if "signal" in req:
            if req["signal"] in self.live:
                try:
                    os.killpg(req["signal"], req["sig"])
                except (ProcessLookupError, PermissionError):
                    pass
            return None
        become = Become(tuple(req["argv"]), req["log"], os.getpid(),
                        (self.requests, self.replies, self.wake_r, self.wake_w))
        sys.stdout.flush()
        sys.stderr.flush()
        try:
            pid = os.fork()
        except OSError as err:
            self.reply(failed=req["spawn"], error=f"fork: {err.strerror or err}")
            return None
        if pid == 0:
            return become
        self.live.add(pid)
        self.reply(spawned=req["spawn"], pid=pid)
        return None

    def reap(self, block: bool) -> None:
        while self.live:
            try:
                pid, status = os.waitpid(-1, 0 if block else os.WNOHANG)
            except ChildProcessError:
                self.live.clear()
                return
            if pid == 0:
                return
            self.live.discard(pid)
            self.reply(exit=pid, code=os.waitstatus_to_exitcode(status))

    def shut_down(self) -> None:
        """The supervisor is gone or done: what is left of the children is killed and reaped."""
        for pid in list(self.live):
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        try:
            self.reap(block=True)
        except BrokenPipeError:
            pass


def become(b: Become) -> None:
    """In the forked child: a new session, the server's lifeline, its own stdio, fresh
    signal dispositions and Python-level randomness, then ``python -m`` of its module.
    Never returns to the server's loop: the module's exit is the process's exit."""
    os.setsid()
    die_with_parent(b.server)
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    for fd in b.inherited:
        os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    log = os.open(b.log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(log)
    random.seed()
    import setproctitle
    setproctitle.setproctitle(" ".join(b.argv))
    module = b.argv[2]
    sys.argv = [module, *b.argv[3:]]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


def main(argv: list[str] | None = None) -> int | None:
    ap = argparse.ArgumentParser(prog="python -m scc.sil.forkserver")
    ap.add_argument("--config", required=True, help="the run's scenario (to load its kernels)")
    ap.add_argument("--preload", required=True, help="modules the services run, comma separated")
    ap.add_argument("--requests", type=int, required=True, help="fd of the requests pipe")
    ap.add_argument("--replies", type=int, required=True, help="fd of the replies pipe")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    server = Server(args.requests, args.replies)
    for module in filter(None, args.preload.split(",")):
        preload(module)
    warm(args.config)
    gc.collect()
    gc.freeze()                        # the children's collectors never scan the loaded code
    server.reply(ready=os.getpid(), s=round(time.monotonic() - t0, 3))
    child = server.serve()
    if child is None:
        return 0
    become(child)
    return None


if __name__ == "__main__":
    code = main()
    if code is not None:
        sys.exit(code)

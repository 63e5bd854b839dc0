"""What every SIL process shares: its command line, the scenario and world it loads, the bus it
opens, the one-line error it dies with, the lockstep clock messages, and the CC's ready and
flight-phase lines that the launcher's progress display reads from its log."""
from __future__ import annotations

import argparse
import faulthandler
import gc
import os
import queue
import re
import signal
import time
import traceback
import sys
from dataclasses import dataclass

import numpy as np

from scc.config import ConfigError, Scenario, load_scenario
from scc.world import World
from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint


class ProcessError(RuntimeError):
    """A SIL process cannot go on; the message says why in one line."""


@dataclass
class Context:
    name: str
    args: argparse.Namespace
    scenario: Scenario
    world: World
    keys: Keys
    bus: Bus
    seed: int

    @property
    def slots(self) -> int:
        return self.args.slots if getattr(self.args, "slots", None) else self.scenario.slots

    @property
    def slot_ms(self) -> int:
        return int(round(self.scenario.dynamics.slot_s * 1000))


def parser(prog: str, *, uav: bool = False, out: bool = False, slots: bool = False) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog)
    ap.add_argument("--config", required=True, help="scenario YAML")
    ap.add_argument("--connect", default=None if uav else "tcp/127.0.0.1:7447",
                    help="Zenoh router locator" + (" (none: a standalone vehicle)" if uav else ""))
    ap.add_argument("--zenoh-config", default=None, metavar="FILE",
                    help="Zenoh JSON5 configuration (credentials, lease) written by the launcher")
    ap.add_argument("--key-file", default=None, metavar="FILE",
                    help="MAVLink signing key file (none: unsigned links)")
    ap.add_argument("--seed", type=int, default=None, help="run seed (default: scenario)")
    ap.add_argument("--realtime", action="store_true", help="wall-clock slots")
    if uav:
        ap.add_argument("--uav", required=True, help="1-based UAV_A id(s), comma separated")
        ap.add_argument("--mavlink", default=None,
                        help="also serve the vehicle on this MAVLink connection (e.g. udpout:127.0.0.1:14560)")
        ap.add_argument("--restarted", action="store_true",
                        help="started again after a crash (the supervisor adds it): the scenario's "
                             "vehicle events at or before its first tick are not fired again")
    if out:
        ap.add_argument("--out", required=True, help="run output directory")
    if slots:
        ap.add_argument("--slots", type=int, default=None)
    return ap


class Terminated(BaseException):
    """SIGTERM reached the process (from the supervisor stopping the run, or from anyone else):
    raised in the main thread so that its ``finally`` blocks run, then :func:`run_main` closes
    the Zenoh session and the process dies by SIGTERM, as the sender asked. A ``BaseException``,
    as ``KeyboardInterrupt`` is: no ``except Exception`` on the way may swallow it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def _term(signum, _frame):
    raise Terminated(signum)


def die_by(signum: int) -> None:
    """End the process by ``signum`` with its default action, so that the parent sees a death
    by that signal (``waitpid``: WIFSIGNALED; Popen: returncode -signum), which the supervisor
    restarts under ``sil.restart: on-failure``; 128 + signum if the signal did not end it."""
    signal.signal(signum, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signum})
    os.kill(os.getpid(), signum)
    os._exit(128 + signum)


def warm_up(world: World) -> None:
    """Call every per-slot role function once on scratch data, so that loading the compiled
    code does not fall into the first slot (it would miss a real-time deadline)."""
    from scc.models.blocklength import success_probability
    from scc.cc_core import CcCore
    from scc.models.channel import snr
    from scc.models.dynamics import step_truth
    from scc.records import UeModel
    from scc.slot import link_delivery, ue_errors, vehicle_sense
    w = world
    m, p = w.n_ue, w.plant
    f = np.zeros
    CcCore(w).warm_up()
    link_delivery(np.ones(1), np.zeros(1), np.ones(1), np.zeros(1, np.bool_))
    success_probability(100.0, snr(w.mean_snr[0], 1.0), 256.0)
    vehicle_sense(f(6), w.hps[0], w.beacons_of(0), 1.0, 0.5, 0.1, f(7), f(3), f(4))
    step_truth(p.a, p.b, p.q_w_chol, f(6), f(2), f(6), f(6))
    ue_errors(UeModel.build(w), f((w.n_uav, 6)), f((m, w.serving.shape[1])), f(m))


def freeze_heap() -> None:
    """Collect garbage, then put every object alive now out of the collector's reach for good
    (``gc.freeze``): a process's long-lived state (hundreds of vehicles' links, parsers, models)
    is never scanned again. Called once that state is built (before a process says it is ready,
    and by the CC again before slot 0): a full collection of the CC's heap at 500 vehicles took
    180-240 ms, inside a real-time slot."""
    gc.collect()
    gc.freeze()


def setup(name: str, args: argparse.Namespace) -> Context:
    signal.signal(signal.SIGTERM, _term)
    faulthandler.register(signal.SIGUSR1, all_threads=True)   # kill -USR1 PID: stacks to the log
    sc = load_scenario(args.config)
    world = World.build(sc)
    warm_up(world)
    keys = Keys(sc.sil.key_prefix)
    bus = Bus.connect(ZenohEndpoint(connect=(args.connect,), config_file=args.zenoh_config))
    _OPEN_BUSES.append(bus)
    seed = sc.seed if args.seed is None else args.seed
    return Context(name, args, sc, world, keys, bus, seed)


_OPEN_BUSES: list[Bus] = []
"""The process's Zenoh session(s), opened by :func:`setup`: :func:`run_main` closes them on
every way out (process-wide by nature: one per OS process)."""


def run_main(name: str, body) -> int:
    """Run `body()`; turn expected failures into one line on stderr and exit code 1/2.

    Whatever happens the Zenoh session is closed first, and the process then ends without
    Python's finalisers: a session left to zenoh's destructor at interpreter exit can panic
    ("close operation timed out"), which would print a Rust backtrace instead of our one line.
    SIGTERM (:class:`Terminated`) is one line too, ``NAME: terminated by SIGTERM``, and the
    process then dies by SIGTERM (:func:`die_by`): to the supervisor a death by a signal, as a
    SIGKILL is (it restarts it under ``sil.restart: on-failure`` unless it is stopping the run
    itself)."""
    code, signalled = 0, None
    try:
        ctx = body()
        if isinstance(ctx, Context):           # let the last puts leave before the session closes
            time.sleep(0.3)
    except ConfigError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        code = 2
    except (ProcessError, ConnectionError) as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        code = getattr(err, "exit_code", 1)
    except KeyboardInterrupt:
        code = 130
    except Terminated as sig:
        print(f"{name}: terminated by {sig}", file=sys.stderr)
        signalled = sig.signum
    except Exception:  # noqa: BLE001 - a bug: its traceback, then the same clean exit
        traceback.print_exc()
        code = 1
    signal.signal(signal.SIGTERM, signal.SIG_IGN)     # on the way out: nothing cuts the clean-up
    for bus in _OPEN_BUSES:
        try:
            bus.close(timeout_s=2.0)
        except Exception:  # noqa: BLE001 - closing is best effort on the way out
            pass
    sys.stdout.flush()
    sys.stderr.flush()
    if signalled is not None:
        die_by(signalled)
    os._exit(code)


def get(q: "queue.Queue", timeout: float, what: str, bus: Bus | None = None):
    """The next sample; ProcessError after ``timeout`` naming what was awaited, and saying
    so when the reason is that the Zenoh session itself was dropped."""
    try:
        return q.get(timeout=timeout)
    except queue.Empty:
        raise timed_out(timeout, what, bus) from None


def timed_out(timeout: float, what: str, bus: Bus | None) -> ProcessError:
    """The error of a wait that timed out: a dropped Zenoh session is named as such."""
    if bus is not None and not bus.connected():
        return ProcessError(f"lost the Zenoh session to the router (lease expired or router gone) "
                            f"while waiting for {what}")
    return ProcessError(f"timed out after {timeout:.0f} s waiting for {what}")


CC_READY = "cc ready"
"""The CC's first line: it has loaded its scenario and is about to connect to the vehicles."""
_FLIGHT = "cc: flight phase: {ready} of {total} vehicles ready"
_FLIGHT_LINE = re.compile(r"cc: flight phase: (\d+) of (\d+) vehicles ready(?:; waiting for (.*))?$")


def flight_report(ready: int, total: int, waiting: str = "") -> str:
    """The CC's flight-phase line: how many vehicles are ready, and which it waits for."""
    return _FLIGHT.format(ready=ready, total=total) + (f"; waiting for {waiting}" if waiting else "")


def read_flight_report(line: str) -> tuple[int, int, str] | None:
    """(ready, total, waiting) of a :func:`flight_report` line; None for any other line."""
    found = _FLIGHT_LINE.search(line.rstrip())
    return (int(found[1]), int(found[2]), found[3] or "") if found else None

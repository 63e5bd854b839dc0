"""What every SIL process shares: its command line, the scenario and world it loads, the bus it
opens, the one-line error it dies with, and the lockstep clock messages."""
from __future__ import annotations

import argparse
import json
import queue
import signal
import struct
import time
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import ConfigError, Scenario, load_scenario
from ..world import World
from .keys import Keys
from .transport import Bus, ZenohEndpoint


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

    def eval_summary_key(self) -> str:
        return f"{self.keys.prefix}/eval/summary"


def parser(prog: str, *, uav: bool = False, out: bool = False, slots: bool = False) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog)
    ap.add_argument("--config", required=True, help="scenario YAML")
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh router locator")
    ap.add_argument("--seed", type=int, default=None, help="run seed (default: scenario)")
    ap.add_argument("--realtime", action="store_true", help="wall-clock slots")
    if uav:
        ap.add_argument("--uav", required=True, help="1-based UAV_A id(s), comma separated")
        ap.add_argument("--mavlink", default=None,
                        help="also serve the vehicle on this MAVLink connection (e.g. udpout:127.0.0.1:14560)")
    if out:
        ap.add_argument("--out", required=True, help="run output directory")
    if slots:
        ap.add_argument("--slots", type=int, default=None)
    return ap


def _term(signum, _frame):  # SIGTERM -> clean SystemExit through finally blocks
    raise SystemExit(128 + signum)


def warm_up(world: World) -> None:
    """Call every per-slot role function once on scratch data, so that loading the compiled
    code does not fall into the first slot (it would miss a real-time deadline)."""
    from ..blocklength import success_probability
    from ..cc_core import CcCore
    from ..channel import snr
    from ..dynamics import step_truth
    from ..records import UeModel
    from ..slot import link_delivery, ue_errors, vehicle_sense
    w = world
    m, p = w.n_ue, w.plant
    f = np.zeros
    CcCore(w).warm_up()
    link_delivery(np.ones(1), np.zeros(1), False, 0.0, np.zeros(1, np.bool_))
    success_probability(100.0, snr(w.mean_snr[0], 1.0), 256.0)
    vehicle_sense(f(6), w.hps[0], w.beacons_of(0), 1.0, 0.5, 0.1, f(7), f(3), f(4))
    step_truth(p.a, p.b, p.q_w_chol, f(6), f(2), f(6), f(6))
    ue_errors(UeModel.build(w), f((w.n_uav, 6)), f((m, w.serving.shape[1])), f(m))


def setup(name: str, args: argparse.Namespace) -> Context:
    signal.signal(signal.SIGTERM, _term)
    sc = load_scenario(args.config)
    world = World.build(sc)
    warm_up(world)
    keys = Keys(sc.sil.key_prefix)
    bus = Bus.connect(ZenohEndpoint(connect=(args.connect,)))
    seed = sc.seed if args.seed is None else args.seed
    return Context(name, args, sc, world, keys, bus, seed)


def run_main(name: str, body) -> int:
    """Run `body()`; turn expected failures into one line on stderr and exit code 1/2."""
    try:
        ctx = body()
        if isinstance(ctx, Context):           # let the last puts leave before the session closes
            time.sleep(0.3)
            ctx.bus.close()
        return 0
    except ConfigError as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
    except (ProcessError, ConnectionError) as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def tick(slot: int, final: bool = False) -> dict[str, Any]:
    return {"slot": int(slot), "final": bool(final)}


def loads(data: bytes, where: str) -> dict:
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError) as err:
        raise ProcessError(f"bad JSON on {where}: {err}") from None
    if not isinstance(obj, dict):
        raise ProcessError(f"bad message on {where}: expected an object")
    return obj


TRUTH = struct.Struct("<q6d")


def pack_truth(slot: int, x: np.ndarray) -> bytes:
    """The truth sample of one UAV_A: slot, then x (float64, exact)."""
    return TRUTH.pack(int(slot), *map(float, x))


def unpack_truth(data: bytes) -> tuple[int, np.ndarray]:
    if len(data) != TRUTH.size:
        raise ProcessError(f"truth sample of {len(data)} bytes, expected {TRUTH.size}")
    v = TRUTH.unpack(data)
    return v[0], np.array(v[1:])


def get(q: "queue.Queue", timeout: float, what: str):
    try:
        return q.get(timeout=timeout)
    except queue.Empty:
        raise ProcessError(f"timed out after {timeout:.0f} s waiting for {what}") from None

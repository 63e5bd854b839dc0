"""The radio between the vehicles and the CC.

Per slot it draws the Rayleigh fading of every UAV_B -> BS link (publishing the channel state
the CC estimates), and each sensing report part that crosses beacon link k of UAV_A j is
delivered with the finite-blocklength success probability (eq. 70-71) of the blocklength the
CC allocated to it times the scenario's factor on the link (its faults and timed link events,
:class:`scc.link_faults.SensingFaults`: the batch engine's numbers), unless a run-time fault
blocks it. Command links (CC -> UAV_A) are perfect unless a loss rate, a timed command event or
a run-time fault says otherwise (:class:`scc.link_faults.CommandFaults`, judged at the sim time
of the tick a datagram follows). Every frame passed or dropped is counted, with the reason.

The radio never parses MAVLink: a part is known by its key (UAV_A j, beacon link k) and the
slot it reports, which travels in the Zenoh attachment (:mod:`scc.bus.protocol`).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from scc import streams
from scc.link_faults import CommandFaults, SensingFaults
from scc.models.blocklength import success_probability
from scc.models.channel import snr
from scc.slot import link_delivery
from scc.world import World


@dataclass
class RuntimeFaults:
    """Faults set through the control key: {"block": {"uav": 4, "slots": 5}} (sensing links),
    {"block_commands": {"uav": 4, "slots": 5}} (the CC -> UAV_A link), {"forced_loss_rate": x},
    {"command_loss_rate": x}, {"latency_ms": x}, {"clear": true}."""

    blocked_until: dict[int, int] = field(default_factory=dict)   # uav (1-based) -> last slot
    commands_blocked_until: dict[int, int] = field(default_factory=dict)
    forced_loss_rate: float | None = None
    command_loss_rate: float | None = None
    latency_ms: float | None = None


class LinkModel:
    """The state of all links for the current slot; transport-free so that it can be tested."""

    def __init__(self, world: World, seed: int) -> None:
        self.world = world
        sc = world.scenario
        self.fading = [streams.fading(seed, i + 1) for i in range(world.n_beacon)]
        self.transmission = [streams.transmission(seed, j + 1) for j in range(world.n_uav)]
        self.command_loss = [streams.command_loss(seed, j + 1) for j in range(world.n_uav)]
        self.jitter = [streams.command_jitter(seed, j + 1) for j in range(world.n_uav)]
        self.sensing_faults = SensingFaults(world, seed)
        self.command_faults = CommandFaults(world, seed)
        self.keep = np.ones((world.n_uav, 3))          # the slot's factor on every sensing link
        self.time_s: float | None = None               # sim time of the last tick (None: flight phase)
        self.data_bits = float(sc.radio.data_bits)
        self.slot = -1
        self.gain = np.zeros(world.n_beacon)
        self._next_gain: np.ndarray | None = None      # the next slot's channel, drawn early
        self.uniforms = np.zeros((world.n_uav, 3))
        self.expected: dict[tuple[int, int], float] = {}   # (uav 0-based, k) -> theta
        self.allocated = False
        self.done_reported = False
        self.handled: set[tuple[int, int]] = set()
        self.faults = RuntimeFaults()
        self.counts: Counter = Counter()

    # ---- slot -----------------------------------------------------------------------------
    def start_slot(self, t: int) -> list[float]:
        """The channel of slot t (its CSI). The slot just started may start again (a resumed CC
        repeats the slot it had not finished): same gains and draws, bookkeeping afresh."""
        if t == self.slot and t >= 0:
            self.counts["slot_repeated"] += 1
        elif t != self.slot + 1:
            raise ValueError(f"link emulator: slot {t} after {self.slot}")
        else:
            self.slot = t
            self.gain = self.next_gain() if self._next_gain is None else self._next_gain
            self._next_gain = None
            self.uniforms = np.array([s.next() for s in self.transmission])
            self.keep = self.sensing_faults.keep(t, 1)[0]
        self.expected, self.handled = {}, set()
        self.allocated = False
        self.done_reported = False
        return [float(g) for g in self.gain]

    def next_gain(self) -> np.ndarray:
        """The channel of slot ``slot + 1``, drawn now (lockstep: its CSI goes to the CC as
        soon as the slot is done) and kept for :meth:`start_slot`: the same draws in the same
        order as at the slot's start; the current slot's channel is untouched (a repeat of it
        still has its own)."""
        if self._next_gain is None:
            self._next_gain = np.array([s.next()[0] for s in self.fading])
        return self._next_gain

    def allocate(self, t: int, links: list) -> None:
        if t != self.slot:
            self.counts["alloc_wrong_slot"] += 1
            return
        for j, k, theta in links:
            self.expected[(int(j) - 1, int(k))] = float(theta)
        self.allocated = True

    def complete(self) -> bool:
        """Every scheduled report part of the slot was delivered or dropped."""
        return self.allocated and self.handled >= set(self.expected)

    def report_done(self) -> bool:
        """True once per slot, when the slot is complete: time to publish slot_done."""
        if self.slot < 0 or self.done_reported or not self.complete():
            return False
        self.done_reported = True
        return True

    def blocked_at_run_time(self, j: int) -> bool:
        return self.faults.blocked_until.get(j + 1, -1) >= self.slot

    def link_keep(self, j: int, k: int) -> float:
        """The factor on P^(s) of link k of UAV_A j (0-based) this slot: the scenario's
        (faults, events), or a run-time forced loss instead of faults.forced_loss_rate."""
        keep = float(self.keep[j, k])
        f = self.faults.forced_loss_rate
        if f is None or keep == 0.0:
            return keep
        scenario = 1.0 - self.world.scenario.faults.forced_loss_rate
        return keep / scenario * (1.0 - f) if scenario > 0 else 0.0

    # ---- frames ---------------------------------------------------------------------------
    def sensing_part(self, j: int, k: int, slot: int) -> bool:
        """Deliver (True) or drop one sensing-report part of UAV_A j (0-based) on beacon link k,
        reporting slot ``slot``."""
        if not (0 <= j < self.world.n_uav and 0 <= k < 3):
            self.counts["sense_dropped_malformed"] += 1
            return False
        if slot != self.slot:
            self.counts["sense_dropped_late" if slot < self.slot else "sense_dropped_early"] += 1
            return False
        if (j, k) not in self.expected or (j, k) in self.handled:
            self.counts["sense_dropped_unscheduled"] += 1
            return False
        self.handled.add((j, k))
        theta = self.expected[(j, k)]
        b = self.world.triples[j, k]
        gamma = snr(self.world.mean_snr[b], self.gain[b])
        ps = np.array([success_probability(theta, gamma, self.data_bits)])
        out = np.zeros(1, np.bool_)
        blocked = self.blocked_at_run_time(j) or self.keep[j, k] == 0.0
        keep = 0.0 if blocked else self.link_keep(j, k)
        link_delivery(ps, self.uniforms[j, k:k + 1], np.array([keep]), out)
        if out[0]:
            self.counts["sense_delivered"] += 1
            return True
        reason = "blocked" if blocked else ("fading" if self.uniforms[j, k] >= ps[0] else "forced_loss")
        self.counts[f"sense_dropped_{reason}"] += 1
        return False

    def request_lost(self, j: int, slot: int) -> None:
        """The CC's sensing request to UAV_A j (0-based) for ``slot`` was dropped on the command
        link: its report will never come, so its scheduled parts count as dropped now."""
        if slot != self.slot:
            return
        for k in range(3):
            if (j, k) in self.expected and (j, k) not in self.handled:
                self.handled.add((j, k))
                self.counts["sense_dropped_no_request"] += 1

    def command(self, j: int) -> bool:
        """Deliver (True) or drop one CC -> UAV_A frame blob of UAV_A j (0-based), sent after
        the tick at :attr:`time_s`."""
        if self.faults.commands_blocked_until.get(j + 1, -2) >= self.slot:
            self.counts["command_dropped_blocked"] += 1
            return False
        keep = self.command_faults.keep(j + 1, self.time_s)
        rate = self.faults.command_loss_rate
        if rate is not None:                    # a run-time rate replaces the scenario's
            base = self.command_faults.base
            keep = 0.0 if base == 0 else keep / base * (1.0 - rate)
        if keep == 0.0:
            self.counts["command_dropped_event" if self.command_faults.base > 0
                        else "command_dropped_loss"] += 1
            return False
        if keep < 1.0 and self.command_loss[j].next()[0] < 1.0 - keep:
            self.counts["command_dropped_loss"] += 1
            return False
        self.counts["command_delivered"] += 1
        return True

    def telemetry_crosses(self) -> bool:
        """A vehicle -> CC datagram crosses unless a radio blackout is on."""
        if self.command_faults.blackout(self.time_s):
            self.counts["telemetry_dropped_blackout"] += 1
            return False
        return True

    CONTROL_KEYS = ("clear", "block", "block_commands", "forced_loss_rate", "command_loss_rate",
                    "latency_ms")

    def control(self, msg: dict) -> None:
        """Apply a run-time fault command (see RuntimeFaults); ValueError says what is wrong."""
        unknown = sorted(set(msg) - set(self.CONTROL_KEYS))
        if unknown or not msg:
            raise ValueError(f"fault command: unknown field {unknown[0]!r}" if unknown
                             else "fault command: empty")
        if "clear" in msg and not isinstance(msg["clear"], bool):
            raise ValueError("clear must be true or false")
        if msg.get("clear"):
            self.faults = RuntimeFaults()
        for kind, until in (("block", self.faults.blocked_until),
                            ("block_commands", self.faults.commands_blocked_until)):
            if kind in msg:
                b = msg[kind]
                if not isinstance(b, dict):
                    raise ValueError(f"{kind}: expected {{\"uav\": j, \"slots\": n}}")
                uav, slots = b.get("uav"), b.get("slots", 1)
                if (isinstance(uav, bool) or not isinstance(uav, int) or not 1 <= uav <= self.world.n_uav
                        or isinstance(slots, bool) or not isinstance(slots, int) or slots < 1):
                    raise ValueError(f"{kind}: uav must be an integer 1..{self.world.n_uav}, slots >= 1")
                until[uav] = self.slot + slots
        for key, high in (("forced_loss_rate", 1.0), ("command_loss_rate", 1.0), ("latency_ms", 60_000.0)):
            if key in msg:
                v = msg[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= high:
                    raise ValueError(f"{key} must be a number in [0, {high:g}], got {v!r}")
                setattr(self.faults, key, float(v))
        self.counts["control_applied"] += 1

    def latency_s(self, uav: int | None = None) -> float:
        """The real-time delivery delay of a datagram of UAV_A ``uav`` (1-based): a timed
        latency event's (with its jitter: one uniform of the vehicle's jitter stream), else
        the run-time fault's, else faults.added_latency_ms."""
        lat = None if uav is None else self.command_faults.latency_on(uav, self.time_s)
        if lat is not None:
            self.counts["command_delayed_event"] += 1
            return lat.delay_s(float(self.jitter[uav - 1].next()[0]))
        v = self.faults.latency_ms
        return (self.world.scenario.faults.added_latency_ms if v is None else v) / 1000.0

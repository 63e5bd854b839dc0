"""What the scenario does to the links, slot by slot: the faults and the timed link events.

Sensing links (the batch engine and the radio, same numbers): report part k of UAV_A j in slot t
crosses iff u_{j,t,k} < P^(s) keep[t, j, k] (eq. 70 with the scenario's losses), where keep is
the product of (1 - ``faults.forced_loss_rate``), 0 for a block (``faults.blocked_links``,
``sensing_block``, ``beacon_silent``, ``radio_blackout``), (1 - probability) for a
``sensing_loss`` and k or h for a ``burst_loss`` in its good or bad state. Without events keep is
exactly 1 - forced loss, so runs are unchanged.

Command links (the radio only, :class:`CommandFaults`): a CC -> UAV_A datagram sent after the
SIL tick at sim time tau crosses with probability keep(tau), the product of 0 for a
``command_outage`` or ``radio_blackout``, (1 - probability) for a ``command_loss``, k or h for a
command-link ``burst_loss`` and (1 - ``faults.command_loss_rate``).

Windows: see :mod:`scc.events` (a sensing link of slot t at the sim time t Δt its reports cross,
a command at the time of the tick it follows).
"""
from __future__ import annotations

import math

import numpy as np

from . import streams
from .events import CommandLatency, Event
from .models.burst import GilbertElliott
from .world import World

_BLOCKING = ("sensing_block", "beacon_silent", "radio_blackout")


def burst_stream(seed: int, index: int) -> streams.Stream:
    """The uniforms of the Gilbert-Elliott chain of ``events[index]``: one per slot."""
    return streams.Stream(seed, f"burst_loss/event{index}", "uniform", 1)


class _Window:
    """One event's slots: those whose reports cross at a sim time t Δt in [at_s, end)."""

    def __init__(self, ev: Event, slot_s: float) -> None:
        self.first = max(0, math.ceil(ev.at_s / slot_s - 1e-9))
        end = ev.end_s(math.inf)
        self.stop = math.inf if math.isinf(end) else max(self.first, math.ceil(end / slot_s - 1e-9))

    def mask(self, t0: int, n: int) -> np.ndarray:
        t = np.arange(t0, t0 + n)
        return (t >= self.first) & (t < self.stop)


def link_mask(world: World, ev: Event) -> np.ndarray:
    """(N_A, 3) bool: the sensing links (UAV_A j, part k) the event acts on."""
    body = ev.body
    if ev.kind == "radio_blackout":
        return np.ones((world.n_uav, 3), dtype=np.bool_)
    beacon = getattr(body, "beacon", None)
    if beacon is not None:
        return world.triples == beacon - 1
    out = np.zeros((world.n_uav, 3), dtype=np.bool_)
    out[body.uav - 1] = True
    return out


def _is_sensing(ev: Event) -> bool:
    return ev.link_only or ev.kind == "radio_blackout"


class SensingFaults:
    """keep[t, j, k] and the blocked mask of a run's sensing links (module docstring).

    ``seed`` is needed for burst losses only (their chains are random); :meth:`blocked` needs none.
    """

    def __init__(self, world: World, seed: int | None = None) -> None:
        sc = world.scenario
        self.world = world
        self.slot_s = sc.dynamics.slot_s
        self.base = 1.0 - float(sc.faults.forced_loss_rate)
        self.events = [(i, ev, _Window(ev, self.slot_s), link_mask(world, ev))
                       for i, ev in enumerate(sc.events) if _is_sensing(ev)]
        self.chains = {i: GilbertElliott(ev.burst_loss.p, ev.burst_loss.r, burst_stream(seed, i))
                       for i, ev, _, _ in self.events
                       if ev.kind == "burst_loss" and seed is not None}

    def blocked(self, t0: int, n: int) -> np.ndarray:
        """(n, N_A): some sensing link of UAV_A j is blocked in slot t0 + s by a fault or an
        event that blocks (not by a random burst): its sensing cannot succeed."""
        out = self._legacy_blocked(t0, n)
        for _, ev, win, links in self.events:
            if ev.kind in _BLOCKING:
                out |= win.mask(t0, n)[:, None] & links.any(axis=1)[None, :]
        return out

    def keep(self, t0: int, n: int) -> np.ndarray:
        """(n, N_A, 3): the factor on P^(s) of every sensing link in slots t0 .. t0+n-1."""
        w = self.world
        out = np.full((n, w.n_uav, 3), self.base)
        out[self._legacy_blocked(t0, n)] = 0.0
        for i, ev, win, links in self.events:
            slots = win.mask(t0, n)
            if not slots.any():
                continue
            sel = slots[:, None, None] & links[None, :, :]
            if ev.kind in _BLOCKING:
                out[sel] = 0.0
            elif ev.kind == "sensing_loss":
                out[sel] *= 1.0 - ev.sensing_loss.probability
            else:
                b = ev.burst_loss
                if i not in self.chains:
                    raise ValueError(f"events[{i}] burst_loss: its chain needs the run's seed")
                bad = self.chains[i].bad(t0 - win.first, n)
                factor = np.where(bad, b.h, b.k)[:, None, None]
                out[:] = np.where(sel, out * factor, out)
        return out

    def _legacy_blocked(self, t0: int, n: int) -> np.ndarray:
        """faults.blocked_links: slot times in [from_s, to_s], both ends included."""
        out = np.zeros((n, self.world.n_uav), dtype=np.bool_)
        times = self.world.slot_time_s(np.arange(t0, t0 + n))
        for b in self.world.scenario.faults.blocked_links:
            out[(times >= b.from_s) & (times <= b.to_s), b.uav - 1] = True
        return out


class CommandFaults:
    """The scenario's command-link losses of every UAV_A at a tick's sim time (the radio's)."""

    def __init__(self, world: World, seed: int) -> None:
        sc = world.scenario
        self.slot_s = sc.dynamics.slot_s
        self.base = 1.0 - float(sc.faults.command_loss_rate)
        self.events: list[tuple[int, Event]] = []
        self.chains: dict[int, tuple[GilbertElliott, _Window]] = {}
        self.latency = [ev for ev in sc.events if ev.kind == "command_latency"]
        for i, ev in enumerate(sc.events):
            b = ev.burst_loss
            if ev.kind in ("command_outage", "command_loss", "radio_blackout") or (
                    b is not None and b.link == "command"):
                self.events.append((i, ev))
            if b is not None and b.link == "command":
                self.chains[i] = (GilbertElliott(b.p, b.r, burst_stream(seed, i)),
                                  _Window(ev, self.slot_s))

    def keep(self, uav: int, time_s: float | None) -> float:
        """The probability a datagram to UAV_A ``uav`` (1-based) crosses after the tick at
        ``time_s`` (None: the flight phase, before slot 0, where no event acts)."""
        keep = self.base
        if time_s is None:
            return keep
        for i, ev in self.events:
            target = getattr(ev.body, "uav", None)
            if (target is not None and target != uav) or not ev.active(time_s, math.inf):
                continue
            if ev.kind in ("command_outage", "radio_blackout"):
                return 0.0
            if ev.kind == "command_loss":
                keep *= 1.0 - ev.command_loss.probability
            else:
                chain, win = self.chains[i]
                slot = int(math.floor(time_s / self.slot_s + 1e-9))
                b = ev.burst_loss
                keep *= b.h if chain.bad(slot - win.first, 1)[0] else b.k
        return keep

    def blackout(self, time_s: float | None) -> bool:
        """Is a radio blackout on at ``time_s`` (telemetry is dropped too)?"""
        return time_s is not None and any(
            ev.kind == "radio_blackout" and ev.active(time_s, math.inf) for _, ev in self.events)

    def latency_on(self, uav: int, time_s: float | None) -> CommandLatency | None:
        """The latency event on UAV_A ``uav``'s command link at ``time_s``, None if none."""
        if time_s is None:
            return None
        return next((ev.command_latency for ev in self.latency
                     if ev.body.uav == uav and ev.active(time_s, math.inf)), None)

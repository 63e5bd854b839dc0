"""The time axis of the picture of a run: where a slot's values are drawn, the mission events'
windows, the intervals out of the CC's control, and the bins of a long run."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..events import Event

MAX_COLUMNS = 1200
"""Time points a panel draws at most: longer runs are binned (:mod:`scc.run_figure`)."""


def slot_times(n: int, slot_s: float) -> np.ndarray:
    """Where what slot t leaves is drawn: its end, (t + 1) slot_s (the paper's label of the
    slot, :meth:`scc.world.World.slot_time_s`)."""
    return (np.arange(n) + 1.0) * slot_s


def slot_centres(n: int, slot_s: float) -> np.ndarray:
    """Where slot t's sensing is drawn: the middle of its cell [t slot_s, (t + 1) slot_s)."""
    return (np.arange(n) + 0.5) * slot_s


def state_times(n: int, slot_s: float) -> np.ndarray:
    """Where the state x[t] is drawn: the start of slot t, t slot_s."""
    return np.arange(n) * float(slot_s)


@dataclass(frozen=True)
class Band:
    """An event's window on the time axis, [start_s, end_s), and its label."""

    start_s: float
    end_s: float
    label: str


def event_label(ev: Event) -> str:
    """Kind and target: ``command_outage UAV_A 4``, ``beacon_silent UAV_B 2``; a burst loss's
    link and a ground station's mode in brackets."""
    body = ev.body
    uav, beacon = getattr(body, "uav", None), getattr(body, "beacon", None)
    target = f" UAV_A {uav}" if uav is not None else f" UAV_B {beacon}" if beacon is not None else ""
    detail = {"burst_loss": "link", "gcs_mode": "mode"}.get(ev.kind)
    return f"{ev.kind}{target}" + (f" ({getattr(body, detail)})" if detail else "")


def event_bands(events: list[Event], slots: int, slot_s: float) -> list[Band]:
    """The window of every mission event in a run of ``slots`` slots: [at_s, end) in seconds
    of the time axis, the end from :meth:`Event.end_s` with the run's end ``slots * slot_s``
    (an instant, a crash or a mode change, ends where it starts: drawn as a line). The event
    holds slot t when t slot_s lies in it (scc/events.py), so the band covers the cells
    [t slot_s, (t + 1) slot_s) of exactly those slots."""
    run_end_s = slots * slot_s
    return [Band(ev.at_s, ev.end_s(run_end_s), event_label(ev))
            for ev in events if ev.during == "mission"]


def out_of_control(metrics: dict | None, run_end_s: float) -> dict[int, list[tuple[float, float]]]:
    """UAV_A (1-based) -> its intervals out of the CC's control, [from_s, to_s) on the mission
    clock, from a SIL run's metrics.json (an interval still open ends at ``run_end_s``; one of
    the flight phase, before 0, is cut at 0). Empty for a batch run."""
    fleet = ((metrics or {}).get("sil") or {}).get("fleet") or {}
    out = {}
    for uav, rec in (fleet.get("per_vehicle") or {}).items():
        spans = [(max(0.0, float(a)), run_end_s if b is None else float(b))
                 for a, b in rec.get("out_of_control") or ()]
        spans = [(a, b) for a, b in spans if b > a]
        if spans:
            out[int(uav)] = spans
    return out


def takeoff_notes(events: list[Event]) -> list[str]:
    """The takeoff-phase events, which the slot axis cannot show."""
    return [f"{event_label(ev)} at {ev.at_s:g} s" + ("" if ev.duration_s is None
                                                     else f" for {ev.duration_s:g} s")
            for ev in events if ev.during == "takeoff"]


def bin_size(slots: int) -> int:
    """Slots per time point: 1 up to :data:`MAX_COLUMNS` slots, else the fewest that fit."""
    return max(1, math.ceil(slots / MAX_COLUMNS))


def bin_max(values: np.ndarray, k: int) -> np.ndarray:
    """The largest value of every bin of ``k`` consecutive rows (the last bin may be short)."""
    if k == 1:
        return values
    return np.maximum.reduceat(values, np.arange(0, len(values), k), axis=0)


def bin_mean(times: np.ndarray, k: int) -> np.ndarray:
    """The centre of every bin of ``k`` consecutive times."""
    if k == 1:
        return times
    starts = np.arange(0, len(times), k)
    return np.add.reduceat(times, starts) / np.diff(np.append(starts, len(times)))

"""The picture of a run: ``run.png`` in a run directory (``scc sim|sil --out``, ``scc plot``).

One figure, panels stacked over one time axis: sim time from the start of slot 0, the time
base of a scenario's mission events (:mod:`scc.events`) and of the paper's figures. Slot t
(0-based) spans [t dt, (t + 1) dt): its reports cross at t dt, when an event window holds them
(the radio's and the batch engine's rule, :mod:`scc.link_faults`); the paper labels it by its end
(t + 1) dt (README "Slots and time"). What a slot leaves (E[MSE], the ILS error after it) is
drawn at its end, the state x[t] at its start, a sensing in the middle of its slot's cell, so a
band [at_s, end) covers exactly the cells of the slots the event holds:

(a) every UE's expected MSE for the next slot (eq. 38) against MSE_req (log scale when it
    spans decades): the UEs that exceed it in colour, the others grey;
(b) the sensing schedule and its outcome per UAV_A, in the markers and colours of Fig. 10-11:
    sensed, failed (fading, or a loss), failed while its links were blocked, and the blocked
    slots grey; in a SIL run also the intervals each vehicle was out of the CC's control
    (``sil.fleet.per_vehicle[j].out_of_control`` of metrics.json, on the mission clock: the
    events' time base), hatched on its row;
(c) the vehicles' position error |dq| = hypot(x_0, x_1) from the true state (a batch-engine
    record; x[t] is the state at the start of slot t). A SIL record holds no
    truth (the CC never sees it), so there the panel shows the UEs' realised ILS errors, which
    the evaluator computes on the truth;

and the window [at_s, end) of every mission event (``events:``, :mod:`scc.events`) as a shaded
band with its kind and target on every panel. Takeoff-phase events happen before slot 0, off
this axis: a line under the title names them.

Long runs: past :data:`MAX_COLUMNS` slots every series is cut into bins of k slots. A point
shows its bin's largest value (E[MSE], errors), so a single exceedance is never averaged away; a
raster cell is black if a sensing in it failed while blocked, else coloured from sensed (green)
to failed (red) by the share of its sensings lost to fading, else grey if a slot in it was
blocked (:func:`bin_outcomes`).

The figure is drawn without pyplot (no global state, nothing to close) and replaces
``run.png`` atomically.
"""
from __future__ import annotations

import json
import math
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from . import atomic
from .config import ConfigError, Scenario, load_scenario
from .events import Event

FILE = "run.png"
DPI = 110
NEEDED = ("phi", "success", "blocked", "exp_mse", "ils_err")
OPTIONAL = ("pos_err", "x")
"""Traces panel (c) draws when present: the true position errors (every record since they
exist), else the batch engine's state x (older records), else the UEs' ILS errors."""
"""The trace fields the figure needs (scc/trace.py); ``x`` (the truth) is drawn when present."""
MAX_COLUMNS = 1200
"""Time points a panel draws at most: longer runs are binned (module docstring)."""
MARKER_CELLS = (400, 40)
"""Up to this many slots and UAV_A the raster draws one marker per sensing (Fig. 10-11);
beyond, one coloured cell per slot (or bin) and UAV_A."""
HIGHLIGHTED = 8
"""At most this many series of a panel get their own colour and legend entry."""

# ---- sensing outcomes (shared with the reproduction's Fig. 6-7, 9-11) -------------------------
NOTHING, LINK_BLOCKED, SENSED, FADED, FAILED_BLOCKED = range(5)
"""A UAV_A's sensing in a slot: none, none on a blocked link, and the three outcomes."""
BLOCKED_COLOR = "0.85"
OUTCOME_STYLE = {SENSED: ("sensed", "o", "tab:green", 1.0),
                 FADED: ("failed (fading)", "X", "tab:red", 1.6),
                 FAILED_BLOCKED: ("failed (blocked)", "s", "k", 1.0)}
"""category: (legend label, marker, colour, marker size factor)."""
OUT_OF_CONTROL = dict(facecolor="none", edgecolor="tab:orange", hatch="////", lw=0.8)
"""How an interval out of the CC's control is drawn on a vehicle's row."""
BAND_COLORS = ("tab:purple", "tab:orange", "tab:cyan", "tab:brown", "tab:pink", "tab:olive",
               "tab:blue")
"""Event bands: colours away from the outcomes' green, red and black."""


class RunFigureError(RuntimeError):
    """The figure cannot be drawn; the message names the file and why, in one line."""


def outcomes(phi: np.ndarray, success: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """(T, N_A) outcome categories from the (T, N_A) schedule, success and blocking traces."""
    phi, success, blocked = (np.asarray(a, dtype=bool) for a in (phi, success, blocked))
    cat = np.where(blocked, LINK_BLOCKED, NOTHING).astype(np.int8)
    failed = phi & ~success
    cat[phi & success] = SENSED
    cat[failed & ~blocked] = FADED
    cat[failed & blocked] = FAILED_BLOCKED
    return cat


def bin_outcomes(cat: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Outcome categories (T, N_A) in bins of ``k`` slots (the last one padded with NOTHING):
    what each bin shows, (B, N_A), and the share of its sensings lost to fading, (B, N_A).
    A bin shows FAILED_BLOCKED if a sensing in it failed while blocked, else SENSED if any
    sensing took place (coloured by the share, from sensed to failed), else LINK_BLOCKED if a
    slot in it was blocked, else NOTHING."""
    n_uav = cat.shape[1]
    pad = np.full(((-len(cat)) % k, n_uav), NOTHING, cat.dtype)
    cells = np.concatenate([cat, pad]).reshape(-1, k, n_uav)
    count = {kind: (cells == kind).sum(axis=1) for kind in (SENSED, FADED, FAILED_BLOCKED)}
    sensed = count[SENSED] + count[FADED]
    shows = np.where((cells == LINK_BLOCKED).any(axis=1), LINK_BLOCKED, NOTHING)
    shows[sensed > 0] = SENSED
    shows[count[FAILED_BLOCKED] > 0] = FAILED_BLOCKED
    return shows.astype(np.int8), count[FADED] / np.maximum(sensed, 1)


def outcome_handles(failed: str | None = None) -> list:
    """Legend entries of the outcomes (``failed``: another label for a failed sensing)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    return [*(Line2D([], [], ls="", marker=m, color=c,
                     label=failed if kind == FADED and failed else label)
              for kind, (label, m, c, _) in OUTCOME_STYLE.items()),
            Patch(color=BLOCKED_COLOR, label="link blocked")]


def outcome_markers(ax, times: np.ndarray, cat: np.ndarray, uavs: tuple[int, ...],
                    slot_s: float = 1.0) -> None:
    """One row per UAV_A of ``uavs`` (1-based, the first on top): a marker per sensing at its
    slot's time and a grey bar over every blocked slot (Fig. 10-11)."""
    size = 22 if len(times) <= 60 else 13
    for row, uav in enumerate(uavs):
        col, y = cat[:, uav - 1], len(uavs) - 1 - row
        spans = [(times[k] - slot_s / 2, slot_s) for k in np.flatnonzero(
            (col == LINK_BLOCKED) | (col == FAILED_BLOCKED))]
        if spans:
            ax.broken_barh(spans, (y - 0.3, 0.6), color=BLOCKED_COLOR, lw=0)
        for kind, (_, marker, color, scale) in OUTCOME_STYLE.items():
            hit = col == kind
            ax.scatter(times[hit], np.full(hit.sum(), y), marker=marker, color=color,
                       s=scale * size)
    ax.set_yticks(range(len(uavs)), [f"UAV_A {u}" for u in reversed(uavs)])


# ---- time ---------------------------------------------------------------------------------------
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


# ---- binning ------------------------------------------------------------------------------------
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


# ---- the run ------------------------------------------------------------------------------------
@dataclass
class Run:
    """What the figure is drawn from."""

    scenario: Scenario
    traces: dict[str, np.ndarray]
    metrics: dict | None = None

    @property
    def slots(self) -> int:
        return len(self.traces["phi"])


def load(run_dir: Path) -> Run:
    """The run in ``run_dir`` (config.yaml, traces.npz, and metrics.json if there); a
    :class:`RunFigureError` naming the file that is missing or unreadable."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFigureError(f"{run_dir}: no such run directory")
    config = run_dir / "config.yaml"
    if not config.is_file():
        raise RunFigureError(f"{config}: no such file (not a run directory)")
    try:
        sc = load_scenario(config)
    except ConfigError as err:
        raise RunFigureError(str(err)) from None
    path = run_dir / "traces.npz"
    if not path.is_file():
        raise RunFigureError(f"{path}: no such file (a run without traces: nothing to draw)")
    if not zipfile.is_zipfile(path):
        raise RunFigureError(f"{path}: not a NumPy .npz archive (or a truncated one)")
    try:
        with np.load(path) as z:
            missing = [k for k in NEEDED if k not in z.files]
            if missing:
                raise RunFigureError(f"{path}: no trace '{missing[0]}' (not a run's traces)")
            traces = {k: z[k] for k in (*NEEDED, *OPTIONAL) if k in z.files}
    except RunFigureError:
        raise
    except Exception as err:  # noqa: BLE001 - any damage to the file: one line naming it
        raise RunFigureError(f"{path}: unreadable ({type(err).__name__}: {err})") from None
    metrics = None
    try:
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        pass                                   # only the title's numbers are missing
    run = Run(sc, traces, metrics if isinstance(metrics, dict) else None)
    check(run, path)
    return run


def check(run: Run, path: Path) -> None:
    """The traces fit the scenario: a RunFigureError naming ``path`` otherwise."""
    sc, tr = run.scenario, run.traces
    n_uav, n_ue = len(sc.geometry.hovering_points_m), sc.geometry.ue_count
    if sc.geometry.ue_positions_m is not None:
        n_ue = len(sc.geometry.ue_positions_m)
    want = {"phi": n_uav, "success": n_uav, "blocked": n_uav, "exp_mse": n_ue, "ils_err": n_ue}
    if "pos_err" in tr:
        want["pos_err"] = n_uav
    slots = len(tr["phi"])
    for key, width in want.items():
        a = tr[key]
        if a.ndim != 2 or a.shape != (slots, width) or slots == 0:
            raise RunFigureError(f"{path}: trace '{key}' has shape {a.shape}, not ({slots or 'T>0'}, "
                                 f"{width}) as config.yaml says")
    if "x" in tr and tr["x"].shape != (slots, n_uav, 6):
        raise RunFigureError(f"{path}: trace 'x' has shape {tr['x'].shape}, not ({slots}, {n_uav}, 6)")


# ---- drawing ------------------------------------------------------------------------------------
def _series(ax, times: np.ndarray, values: np.ndarray, names: list[str], highlight: list[int],
            rest: str) -> None:
    """Many series over time: those in ``highlight`` in colour with a legend entry (at most
    :data:`HIGHLIGHTED`; the others highlighted together), the rest grey."""
    from matplotlib.collections import LineCollection

    def bundle(columns: list[int], label: str, **style) -> None:
        if columns:
            segs = np.stack([np.broadcast_to(times, (len(columns), len(times))),
                             values[:, columns].T], -1)
            ax.add_collection(LineCollection(segs, label=label, **style))
    shown, extra = highlight[:HIGHLIGHTED], highlight[HIGHLIGHTED:]
    colors = ("tab:red", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
              "tab:olive", "tab:cyan")
    for i, c in zip(shown, colors):
        ax.plot(times, values[:, i], color=c, lw=1.2, label=names[i], zorder=3)
    bundle(extra, f"{len(extra)} more", colors="tab:red", lw=0.7, alpha=0.5, zorder=2)
    bundle([i for i in range(values.shape[1]) if i not in highlight], rest, colors="0.7", lw=0.7,
           zorder=1)
    ax.autoscale_view()


def _legend(ax, **kw) -> None:
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0, **kw)


def _bands(ax, bands: list[Band], x_max: float) -> None:
    """Every event's window shaded (an instant: a line), its label at the top (staggered so
    neighbours stay legible; right-aligned to the window's end when it starts near the axis's
    end)."""
    from matplotlib.transforms import blended_transform_factory
    where = blended_transform_factory(ax.transData, ax.transAxes)
    for i, b in enumerate(bands):
        color = BAND_COLORS[i % len(BAND_COLORS)]
        if b.end_s > b.start_s:
            ax.axvspan(b.start_s, b.end_s, color=color, alpha=0.15, lw=0, zorder=0)
        else:
            ax.axvline(b.start_s, color=color, lw=1.4, alpha=0.8, zorder=0)
        late = b.start_s > 0.8 * x_max
        ax.text(min(b.end_s, x_max) if late else b.start_s, 0.97 - 0.13 * (i % 3),
                f" {b.label} ", transform=where, fontsize=7, color=color, va="top",
                ha="right" if late else "left", clip_on=True, zorder=6,
                bbox=dict(boxstyle="square,pad=0.1", fc="w", ec="none", alpha=0.7))


def _cell_colors(shows: np.ndarray, fading_share: np.ndarray) -> np.ndarray:
    """RGB of the raster's cells (:func:`bin_outcomes`): a sensed cell between the colours of
    sensed and failed (fading) by its share; the other categories in their own colour."""
    from matplotlib.colors import to_rgb
    rgb = np.ones((*shows.shape, 3))
    rgb[shows == LINK_BLOCKED] = to_rgb(BLOCKED_COLOR)
    rgb[shows == FAILED_BLOCKED] = to_rgb(OUTCOME_STYLE[FAILED_BLOCKED][2])
    ok, lost = (np.array(to_rgb(OUTCOME_STYLE[kind][2])) for kind in (SENSED, FADED))
    sensed = shows == SENSED
    share = fading_share[sensed][:, None]
    rgb[sensed] = (1 - share) * ok + share * lost
    return rgb


def _mse_panel(ax, run: Run, k: int) -> str:
    req = run.scenario.positioning.mse_req_m2
    mse = run.traces["exp_mse"]
    over = (mse > req).sum(axis=0)
    worst = [int(m) for m in np.lexsort((-mse.max(axis=0), -over)) if over[m]]
    values, times = bin_max(mse, k), bin_mean(slot_times(len(mse), run.scenario.dynamics.slot_s), k)
    names = [f"UE {m + 1} ({over[m]} slots over)" for m in range(mse.shape[1])]
    _series(ax, times, values, names, worst, "UEs within MSE_req")
    ax.axhline(req, color="tab:red", ls="--", lw=1.1, label=f"MSE_req = {req:g} m²")
    if mse.min() > 0 and mse.max() / mse.min() > 50:
        ax.set_yscale("log")
    ax.set_ylabel("E[MSE] (m²)")
    _legend(ax)
    return (f"(a) expected MSE of every UE (eq. 38): {len(worst)} of {mse.shape[1]} UEs over "
            f"MSE_req in {int(over.sum())} UE-slots")


def _schedule_panel(ax, run: Run, k: int) -> str:
    tr, slot_s = run.traces, run.scenario.dynamics.slot_s
    cat = outcomes(tr["phi"], tr["success"], tr["blocked"])
    slots, n_uav = cat.shape
    uavs = tuple(range(1, n_uav + 1))
    markers = slots <= MARKER_CELLS[0] and n_uav <= MARKER_CELLS[1]
    if markers:
        outcome_markers(ax, slot_centres(slots, slot_s), cat, uavs, slot_s)
        ax.set_ylim(-0.6, n_uav - 0.4)
    else:
        ax.imshow(_cell_colors(*bin_outcomes(cat, k)).transpose(1, 0, 2), aspect="auto",
                  interpolation="nearest", origin="upper",   # slot t: [t dt, (t + 1) dt)
                  extent=(0, math.ceil(slots / k) * k * slot_s, n_uav - 0.5, -0.5))
        step = max(1, math.ceil(n_uav / 16))
        ax.set_yticks(range(0, n_uav, step), [f"UAV_A {j + 1}" for j in range(0, n_uav, step)])
    handles = outcome_handles("failed (fading or loss)")
    away = out_of_control(run.metrics, slots * slot_s)
    for uav, spans in away.items():
        row = n_uav - uav if markers else uav - 1            # markers: UAV_A 1 on top
        ax.broken_barh([(a, b - a) for a, b in spans], (row - 0.4, 0.8), zorder=1,
                       **OUT_OF_CONTROL)
    if away:
        from matplotlib.patches import Patch
        handles.append(Patch(**OUT_OF_CONTROL, label="out of the CC's control"))
    _legend(ax, handles=handles)
    by_kind = {kind: int((cat == kind).sum()) for kind in (SENSED, FADED, FAILED_BLOCKED)}
    what = (f"(b) sensing schedule and outcome per UAV_A: {sum(by_kind.values())} sensings, "
            f"{by_kind[FADED]} failed (fading or loss), {by_kind[FAILED_BLOCKED]} while blocked")
    if away:
        what += "; out of control: " + ", ".join(
            f"UAV_A {uav} {sum(b - a for a, b in spans):g} s" for uav, spans in sorted(away.items()))
    if k > 1:
        what += f"; a column is {k} slots, green to red by its share lost to fading"
    return what


def _error_panel(ax, run: Run, k: int) -> str:
    slot_s = run.scenario.dynamics.slot_s
    if "pos_err" in run.traces:
        err = run.traces["pos_err"]
        times, who = slot_times(len(err), slot_s), "UAV_A"
        what = ("true position error of every UAV_A from its hovering point after each slot "
                "(the referee's record: the truth in the batch engine, the evaluator in the SIL)")
        ax.set_ylabel("|Δq| (m)")
    elif "x" in run.traces:
        x = run.traces["x"]
        err = np.hypot(x[..., 0], x[..., 1])
        times, who = state_times(len(err), slot_s), "UAV_A"
        what = "position error of every UAV_A from its hovering point (the truth, x at the slot's start)"
        ax.set_ylabel("|Δq| (m)")
    else:
        err = run.traces["ils_err"]
        times, who = slot_times(len(err), slot_s), "UE"
        what = ("realised ILS error of every UE (the evaluator's, on the truth: a SIL record "
                "holds no vehicle truth)")
        ax.set_ylabel("ILS error (m)")
    peak = err.max(axis=0)
    order = [int(i) for i in np.argsort(-peak, kind="stable")]
    highlight = order if err.shape[1] <= HIGHLIGHTED else order[:5]
    names = [f"{who} {i + 1} (max {peak[i]:.1f} m)" for i in range(err.shape[1])]
    _series(ax, bin_mean(times, k), bin_max(err, k), names, highlight, f"other {who}s")
    ax.set_ylim(bottom=0)
    _legend(ax)
    return f"(c) {what}"


def _title(run: Run, k: int, after: list[Band]) -> str:
    sc, m = run.scenario, run.metrics or {}
    sil = m.get("sil")
    engine = f"SIL, {sil.get('mode', '?')}" if isinstance(sil, dict) else "batch engine"
    lines = [f"{sc.name}: scheme {m.get('scheme', sc.scheme.name)}, {run.slots:,} slots of "
             f"{sc.dynamics.slot_s:g} s, seed {m.get('seed', sc.seed)} [{engine}]"]
    if "service_failure_rate" in m:
        lines.append(f"service failure {m['service_failure_rate']:.3g} of UE-slots, "
                     f"scheduling {m.get('scheduling_rate', float('nan')):.4f} / UAV_A / s"
                     + ("" if k == 1 else f"; every point is the maximum of {k} slots"))
    notes = takeoff_notes(sc.events)
    if notes:
        lines.append("before slot 0 (flight phase, not on this axis): " + "; ".join(notes))
    if after:
        lines.append("after the run's last slot (not drawn): "
                     + "; ".join(f"{b.label} at {b.start_s:g} s" for b in after))
    return "\n".join(lines)


def figure(run: Run):
    """The figure of ``run`` (a matplotlib Figure, not yet saved)."""
    from matplotlib.figure import Figure
    sc, slots = run.scenario, run.slots
    slot_s, n_uav = sc.dynamics.slot_s, run.traces["phi"].shape[1]
    k = bin_size(slots)
    raster = min(3.2, max(0.9, 0.22 * n_uav))
    ratios = [1.3, raster, 1.0]
    bands = event_bands(sc.events, slots, slot_s)
    drawn = [b for b in bands if b.start_s < slots * slot_s]     # starts before the run's end
    title = _title(run, k, [b for b in bands if b not in drawn])
    head_in = 0.35 + 0.17 * title.count("\n")          # fixed margins: a layout engine costs
    width, height = 13.0, 2.3 * sum(ratios) + 0.8 + head_in   # half the drawing time
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw=dict(
        height_ratios=ratios, left=0.8 / width, right=1 - 2.0 / width, bottom=0.55 / height,
        top=1 - (head_in + 0.3) / height, hspace=0.3 * 3 / sum(ratios)))
    panels = [_mse_panel(axes[0], run, k), _schedule_panel(axes[1], run, k),
              _error_panel(axes[2], run, k)]
    x_max = (slots + 0.5) * slot_s
    for ax, what in zip(axes, panels):
        ax.set_title(what, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        _bands(ax, drawn, x_max)
    axes[1].grid(False)
    axes[0].set_xlim(0, x_max)
    axes[-1].set_xlabel("sim time from slot 0 (s): slot t spans [t Δt, (t + 1) Δt), E[MSE] and "
                        "errors at its end" + ("" if k == 1 else f"; {k} slots per point"))
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / height, va="top")
    return fig


def draw(run_dir: Path | str, out: Path | str | None = None, *, scenario: Scenario | None = None,
         traces: dict[str, np.ndarray] | None = None, metrics: dict | None = None) -> Path:
    """Draw the run in ``run_dir`` into ``out`` (default ``run_dir/run.png``) and return its
    path. A run in hand (``scenario`` and ``traces``, as ``scc sim`` has them) is drawn without
    reading it back. :class:`RunFigureError` (one line naming the file) when there is nothing
    to draw or the file cannot be written."""
    run_dir = Path(run_dir)
    if scenario is not None and traces is not None:
        run = Run(scenario, {k: traces[k] for k in (*NEEDED, *OPTIONAL) if k in traces}, metrics)
        check(run, run_dir / "traces.npz")
    else:
        run = load(run_dir)
    path = Path(out) if out is not None else run_dir / FILE
    fig = figure(run)
    try:
        atomic.replace_file(path, lambda f: fig.savefig(f, format="png", dpi=DPI))
    except OSError as err:
        raise RunFigureError(f"{path}: cannot write ({err.strerror or err})") from None
    return path


def draw_after_run(run_dir: Path | str, *, stream: TextIO | None = None, **run) -> Path | None:
    """``run.png`` at the end of a run: never raises, so a figure cannot cost the run its data
    or its exit code; a failure is one warning line on ``stream`` (stderr)."""
    try:
        return draw(run_dir, **run)
    except Exception as err:  # noqa: BLE001 - whatever went wrong, the run stands
        print(f"scc: warning: {Path(run_dir) / FILE} not drawn: {err}",
              file=stream or sys.stderr, flush=True)
        return None

"""The three panels of the picture of a run (E[MSE], the sensing schedule, the position errors),
their event bands, legends and title."""
from __future__ import annotations

import math

import numpy as np

from .outcomes import (BLOCKED_COLOR, FADED, FAILED_BLOCKED, LINK_BLOCKED, OUTCOME_STYLE, SENSED,
                       bin_outcomes, outcome_handles, outcome_markers, outcomes)
from .record import Run
from .timeline import (Band, bin_max, bin_mean, out_of_control, slot_centres, slot_times,
                       state_times, takeoff_notes)

MARKER_CELLS = (400, 40)
"""Up to this many slots and UAV_A the raster draws one marker per sensing (Fig. 10-11);
beyond, one coloured cell per slot (or bin) and UAV_A."""
HIGHLIGHTED = 8
"""At most this many series of a panel get their own colour and legend entry."""
OUT_OF_CONTROL = dict(facecolor="none", edgecolor="tab:orange", hatch="////", lw=0.8)
"""How an interval out of the CC's control is drawn on a vehicle's row."""
BAND_COLORS = ("tab:purple", "tab:orange", "tab:cyan", "tab:brown", "tab:pink", "tab:olive",
               "tab:blue")
"""Event bands: colours away from the outcomes' green, red and black."""


def series(ax, times: np.ndarray, values: np.ndarray, names: list[str], highlight: list[int],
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


def legend(ax, **kw) -> None:
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0, **kw)


def shade_events(ax, bands: list[Band], x_max: float) -> None:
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


def cell_colors(shows: np.ndarray, fading_share: np.ndarray) -> np.ndarray:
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


def mse_panel(ax, run: Run, k: int) -> str:
    req = run.scenario.positioning.mse_req_m2
    mse = run.traces["exp_mse"]
    over = (mse > req).sum(axis=0)
    worst = [int(m) for m in np.lexsort((-mse.max(axis=0), -over)) if over[m]]
    values, times = bin_max(mse, k), bin_mean(slot_times(len(mse), run.scenario.dynamics.slot_s), k)
    names = [f"UE {m + 1} ({over[m]} slots over)" for m in range(mse.shape[1])]
    series(ax, times, values, names, worst, "UEs within MSE_req")
    ax.axhline(req, color="tab:red", ls="--", lw=1.1, label=f"MSE_req = {req:g} m²")
    if mse.min() > 0 and mse.max() / mse.min() > 50:
        ax.set_yscale("log")
    ax.set_ylabel("E[MSE] (m²)")
    legend(ax)
    return (f"(a) expected MSE of every UE (eq. 38): {len(worst)} of {mse.shape[1]} UEs over "
            f"MSE_req in {int(over.sum())} UE-slots")


def schedule_panel(ax, run: Run, k: int) -> str:
    tr, slot_s = run.traces, run.scenario.dynamics.slot_s
    cat = outcomes(tr["phi"], tr["success"], tr["blocked"])
    slots, n_uav = cat.shape
    uavs = tuple(range(1, n_uav + 1))
    markers = slots <= MARKER_CELLS[0] and n_uav <= MARKER_CELLS[1]
    if markers:
        outcome_markers(ax, slot_centres(slots, slot_s), cat, uavs, slot_s)
        ax.set_ylim(-0.6, n_uav - 0.4)
    else:
        ax.imshow(cell_colors(*bin_outcomes(cat, k)).transpose(1, 0, 2), aspect="auto",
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
    legend(ax, handles=handles)
    by_kind = {kind: int((cat == kind).sum()) for kind in (SENSED, FADED, FAILED_BLOCKED)}
    what = (f"(b) sensing schedule and outcome per UAV_A: {sum(by_kind.values())} sensings, "
            f"{by_kind[FADED]} failed (fading or loss), {by_kind[FAILED_BLOCKED]} while blocked")
    if away:
        what += "; out of control: " + ", ".join(
            f"UAV_A {uav} {sum(b - a for a, b in spans):g} s" for uav, spans in sorted(away.items()))
    if k > 1:
        what += f"; a column is {k} slots, green to red by its share lost to fading"
    return what


def error_panel(ax, run: Run, k: int) -> str:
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
    series(ax, bin_mean(times, k), bin_max(err, k), names, highlight, f"other {who}s")
    ax.set_ylim(bottom=0)
    legend(ax)
    return f"(c) {what}"


def heading(run: Run, k: int, after: list[Band]) -> str:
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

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

import sys
from pathlib import Path
from typing import TextIO

import numpy as np

from .. import atomic
from ..config import Scenario
from .outcomes import (BLOCKED_COLOR, FADED, FAILED_BLOCKED, LINK_BLOCKED, NOTHING, OUTCOME_STYLE,
                       SENSED, bin_outcomes, outcome_handles, outcome_markers, outcomes)
from .panels import error_panel, heading, mse_panel, schedule_panel, shade_events
from .record import NEEDED, OPTIONAL, Run, RunFigureError, check, load
from .timeline import (MAX_COLUMNS, Band, bin_max, bin_mean, bin_size, event_bands, event_label,
                       out_of_control, slot_centres, slot_times, state_times, takeoff_notes)

__all__ = ["BLOCKED_COLOR", "FADED", "FAILED_BLOCKED", "LINK_BLOCKED", "NOTHING", "OUTCOME_STYLE",
           "SENSED", "MAX_COLUMNS", "NEEDED", "OPTIONAL", "Band", "Run", "RunFigureError",
           "bin_max", "bin_mean", "bin_outcomes", "bin_size", "check", "draw", "draw_after_run",
           "event_bands", "event_label", "figure", "load", "out_of_control", "outcome_handles",
           "outcome_markers", "outcomes", "slot_centres", "slot_times", "state_times",
           "takeoff_notes"]

FILE = "run.png"
DPI = 110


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
    title = heading(run, k, [b for b in bands if b not in drawn])
    head_in = 0.35 + 0.17 * title.count("\n")          # fixed margins: a layout engine costs
    width, height = 13.0, 2.3 * sum(ratios) + 0.8 + head_in   # half the drawing time
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw=dict(
        height_ratios=ratios, left=0.8 / width, right=1 - 2.0 / width, bottom=0.55 / height,
        top=1 - (head_in + 0.3) / height, hspace=0.3 * 3 / sum(ratios)))
    panels = [mse_panel(axes[0], run, k), schedule_panel(axes[1], run, k),
              error_panel(axes[2], run, k)]
    x_max = (slots + 0.5) * slot_s
    for ax, what in zip(axes, panels):
        ax.set_title(what, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        shade_events(ax, drawn, x_max)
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

"""A UAV_A's sensing outcome in a slot, from the schedule, success and blocking traces, and how
the picture of a run and the reproduction's Fig. 6-7, 9-11 draw it (markers, colours, legend)."""
from __future__ import annotations

import numpy as np

NOTHING, LINK_BLOCKED, SENSED, FADED, FAILED_BLOCKED = range(5)
"""A UAV_A's sensing in a slot: none, none on a blocked link, and the three outcomes."""
BLOCKED_COLOR = "0.85"
OUTCOME_STYLE = {SENSED: ("sensed", "o", "tab:green", 1.0),
                 FADED: ("failed (fading)", "X", "tab:red", 1.6),
                 FAILED_BLOCKED: ("failed (blocked)", "s", "k", 1.0)}
"""category: (legend label, marker, colour, marker size factor)."""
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

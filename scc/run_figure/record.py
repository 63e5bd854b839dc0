"""What the picture of a run is drawn from: a run directory's scenario, traces and metrics,
read and checked against each other (one-line :class:`RunFigureError` naming the file)."""
from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import ConfigError, Scenario, load_scenario

NEEDED = ("phi", "success", "blocked", "exp_mse", "ils_err")
"""The trace fields the figure needs (scc/trace.py)."""
OPTIONAL = ("pos_err", "x")
"""Traces panel (c) draws when present: the true position errors (every record since they
exist), else the batch engine's state x (older records), else the UEs' ILS errors."""


class RunFigureError(RuntimeError):
    """The figure cannot be drawn; the message names the file and why, in one line."""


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

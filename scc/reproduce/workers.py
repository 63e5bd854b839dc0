"""What a worker does with a unit (process pool, Dask worker or the SIL lane): :func:`run_unit`
returns a JSON-serialisable dict, the same for the same unit (all randomness comes from the
unit's seed), with the wall time it took there."""
from __future__ import annotations

import multiprocessing
import os
import time
from pathlib import Path

import numpy as np

from .. import trace
from ..config import scenario_from_dict
from .signals import sigterm_as_interrupt
from .units import SIL, DrawGroup, Unit

SERIES_FIELDS = trace.SERIES        # per-slot fields kept for the time-series figures (Fig. 5-11)


def _series_payload(traces: dict[str, np.ndarray]) -> dict:
    """The per-slot traces as JSON lists; dev = x[:, :, 0:2] when the truth is available."""
    out = {k: np.asarray(traces[k]).astype(int if traces[k].dtype == bool else float).tolist()
           for k in SERIES_FIELDS}
    if "x" in traces:
        out["dev"] = np.asarray(traces["x"])[:, :, 0:2].tolist()
    return out


def _batch_output(unit: Unit, res) -> dict:
    """What a batch unit returns from its engine result."""
    out = {"metrics": res.metrics.data, "serving": res.world.serving.tolist()}
    if unit.count_at:
        out["metrics_at"] = [m.data for m in res.metrics_at]
    if unit.series:
        out["series"] = _series_payload(res.traces)
    return out


def run_batch_unit(unit: Unit) -> dict:
    """A batch-engine run of the unit's scenario; traces when unit.series (Fig. 5-11)."""
    from .. import engine
    sc = scenario_from_dict(unit.config, unit.experiment)
    res = engine.run(sc, slots=unit.slots, seed=unit.seed, scheme=unit.scheme,
                     traces=unit.series, count_at=unit.count_at)
    return _batch_output(unit, res)


def run_batch_group(group: DrawGroup) -> list[dict]:
    """The members of `group` on one set of draws; each member's :func:`run_batch_unit` output."""
    from .. import engine
    units = group.members
    members = [engine.Member(scenario_from_dict(u.config, u.experiment), u.scheme, u.count_at)
               for u in units]
    results = engine.run_many(members, units[0].slots, units[0].seed)
    return [_batch_output(u, res) for u, res in zip(units, results)]


def run_sil_unit(unit: Unit) -> dict:
    """The same scenario through the SIL processes in lockstep (Fig. 11); traces from the CC."""
    from ..sil.launch import run_sil
    from ..world import World
    sc = scenario_from_dict(unit.config, unit.experiment)
    try:
        with sigterm_as_interrupt():      # a cancelled run stops the SIL processes it started
            metrics = run_sil(unit.config_path, sc, slots=unit.slots, seed=unit.seed,
                              out=unit.sil_out, force=True)
    except KeyboardInterrupt:
        if multiprocessing.parent_process() is not None:
            os._exit(130)                 # a pool worker: take no further (queued) SIL unit
        raise
    with np.load(Path(unit.sil_out) / "traces.npz") as tr:
        traces = {k: tr[k] for k in tr.files}
    return {"metrics": metrics, "serving": World.build(sc).serving.tolist(),
            "series": _series_payload(traces), "sil_out": unit.sil_out}


def run_unit(unit: Unit | DrawGroup) -> dict:
    """Entry point of a worker (process pool, Dask worker or the SIL thread): the unit's output
    (a group's: its members' outputs, ``members``) and the wall time it took there."""
    t0 = time.perf_counter()
    if isinstance(unit, DrawGroup):
        out = {"members": run_batch_group(unit)}
    else:
        out = run_sil_unit(unit) if unit.producer == SIL else run_batch_unit(unit)
    out["wall_s"] = time.perf_counter() - t0
    return out

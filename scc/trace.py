"""The run record: the one table of per-slot trace fields, and the one compiled row writer.

:data:`FIELDS` lists every array a run records per slot (``traces.npz``): its name, dtype,
per-slot shape in terms of the world's sizes, unit and meaning (with the paper's equation).
Everything that lays out a trace derives from it:

* :func:`allocate`      the arrays of n slots (the batch engine's traces, the SIL's traces.npz);
* :class:`Traces`       the same arrays as the record the compiled code writes (plus ``on``);
* :func:`row_layout`    (name, shape, dtype) of the CC's row, what the CC's checkpoint stores
                        per slot (``cc.rows``), in table order;
* :func:`names`         the field lists by origin (:data:`CC_ROW`, :data:`RUN_RECORD`,
                        :data:`SERIES`);
* :func:`slot_summary`  the one-line JSON summary of a slot (``slots.jsonl``), from the CC's row.

Who knows what: a field's ``origin`` is ``"cc"`` (the CC's plan and close of the slot, written
by :func:`record_slot`), ``"world"`` (the scenario's link-blocking faults, written by
:func:`record_slot` too), ``"ue"`` (the UEs' realised ILS errors: the batch engine's
:func:`scc.slot.ue_errors`, the SIL's evaluator) or ``"truth"`` (the true state: the batch
engine only, never in a SIL record).

The batch engine and :class:`scc.cc_core.CcCore` write a slot's row with the same compiled
:func:`record_slot`, so the two records cannot disagree on what a row holds.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np

from .tally import slot_symbols
from .world import World

DIMS = ("uav", "ue", "beacon")
"""The world's sizes a per-slot shape may name: N_A, M and N_B."""


@dataclass(frozen=True)
class TraceField:
    """One per-slot array of the run record."""

    name: str
    dtype: type                       # np.bool_ or np.float64
    dims: tuple[str | int, ...]       # per-slot shape: names in DIMS or fixed sizes
    unit: str
    meaning: str                      # with the paper's equation
    origin: str                       # "cc", "world", "ue" or "truth" (module docstring)
    series: bool = False              # kept by the reproduction for its time-series figures

    def shape(self, world: World) -> tuple[int, ...]:
        """The field's per-slot shape in `world`."""
        size = {"uav": world.n_uav, "ue": world.n_ue, "beacon": world.n_beacon}
        return tuple(size[d] if isinstance(d, str) else d for d in self.dims)


FIELDS: tuple[TraceField, ...] = (
    TraceField("phi", np.bool_, ("uav",), "", "phi_j,t: UAV_A j scheduled for sensing (eq. 51)",
               "cc", series=True),
    TraceField("success", np.bool_, ("uav",), "",
               "all three sensing reports of UAV_A j arrived (each with P^(s), eq. 70)",
               "cc", series=True),
    TraceField("blocked", np.bool_, ("uav",), "",
               "the sensing links of UAV_A j are blocked in the slot (faults.blocked_links)",
               "world", series=True),
    TraceField("symbols", np.float64, ("uav",), "symbols",
               "theta_j^1 + theta_j^2 + theta_j^3 spent on UAV_A j (eq. 40, 52)", "cc",
               series=True),
    TraceField("kappa", np.float64, ("uav",), "", "kappa_j,t of the scheduling rule (eq. 50)",
               "cc"),
    TraceField("gamma", np.float64, ("beacon",), "", "SNR gamma_i,t of every UAV_B link (eq. 69)",
               "cc"),
    TraceField("x", np.float64, ("uav", 6), "m, m/s, m/s^2",
               "true deviation state of UAV_A j from its HP at the start of the slot (eq. 11)",
               "truth"),
    TraceField("u", np.float64, ("uav", 2), "m/s^2", "command u_j,t = K x (eq. 14)", "cc"),
    TraceField("qc_diag", np.float64, ("uav", 2), "m^2",
               "diagonal of Q^(c)_dq,t+1, the closed-loop position moment (eq. 29-30)",
               "cc", series=True),
    TraceField("qo_diag", np.float64, ("uav", 2), "m^2",
               "diagonal of Q^(o)_dq,t+1, the open-loop position moment (eq. 29-30)",
               "cc", series=True),
    TraceField("exp_mse", np.float64, ("ue",), "m^2", "E{MSE_m,t+1} of every UE (eq. 38)",
               "cc", series=True),
    TraceField("ils_err", np.float64, ("ue",), "m",
               "realised ILS error ||p^_m - p_m|| after the slot (eq. 16-23)", "ue", series=True),
    TraceField("pos_err", np.float64, ("uav",), "m",
               "true position error ||q_j - HP_j|| of UAV_A j after the slot (the referee's: "
               "the batch engine's truth, the SIL's evaluator)", "ue", series=True),
)
"""The run record, in the order of ``traces.npz`` and of the CC's row records."""

BY_NAME: dict[str, TraceField] = {f.name: f for f in FIELDS}


def names(*origins: str) -> tuple[str, ...]:
    """The fields of the given origins (all fields when none are given), in table order."""
    return tuple(f.name for f in FIELDS if not origins or f.origin in origins)


ALL: tuple[str, ...] = names()
CC_ROW: tuple[str, ...] = names("cc", "world")
"""What the CC knows of a slot (:meth:`scc.cc_core.CcCore.trace_row`, the checkpoint's row)."""
RUN_RECORD: tuple[str, ...] = names("cc", "world", "ue")
"""A SIL run's traces.npz: everything but the truth."""
SERIES: tuple[str, ...] = tuple(f.name for f in FIELDS if f.series)
"""The fields the reproduction keeps for its time-series figures (Fig. 5-7, 9-11)."""

Traces = namedtuple("Traces", ("on",) + ALL, module=__name__)
Traces.__doc__ = """Per-slot trace arrays as the compiled code writes them: one (n, *shape)
array per field of :data:`FIELDS`, and `on` (False: nothing is written)."""


def allocate(n: int, world: World, fields: tuple[str, ...] = ALL) -> dict[str, np.ndarray]:
    """Zeroed arrays of `n` slots of the given fields (default: all), keyed in table order."""
    return {f.name: np.zeros((n, *f.shape(world)), f.dtype) for f in FIELDS if f.name in fields}


def record(arrays: dict[str, np.ndarray], on: bool = True) -> Traces:
    """The :class:`Traces` record over `arrays` (every field of :data:`FIELDS`)."""
    return Traces(on, *(arrays[k] for k in ALL))


def row_layout(world: World) -> tuple[tuple[str, tuple[int, ...], str], ...]:
    """(name, per-slot shape, dtype string) of every field of the CC's row (:data:`CC_ROW`),
    in table order: the layout of one record of the CC's checkpointed rows."""
    return tuple((f.name, f.shape(world), np.dtype(f.dtype).str)
                 for f in FIELDS if f.name in CC_ROW)


SUMMARY_KEYS = ("slot", "scheduled", "succeeded", "symbols", "max_expected_mse", "failing_ues", "u")
"""The keys of a slot's line in ``slots.jsonl`` (:func:`slot_summary`)."""


def slot_summary(slot: int, row: dict[str, np.ndarray], mse_req: float) -> dict:
    """A slot's line of ``slots.jsonl`` from the CC's row: the scheduled and succeeded UAV_A
    and the UEs whose E{MSE} exceeds MSE_req (1-based, as in the paper), the symbols spent,
    the largest E{MSE} and the commands."""
    exp_mse = row["exp_mse"]
    return {"slot": slot, "scheduled": [int(j) + 1 for j in np.flatnonzero(row["phi"])],
            "succeeded": [int(j) + 1 for j in np.flatnonzero(row["success"])],
            "symbols": float(row["symbols"].sum()), "max_expected_mse": float(exp_mse.max()),
            "failing_ues": [int(m) + 1 for m in np.flatnonzero(exp_mse > mse_req)],
            "u": row["u"].tolist()}


_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def record_slot(s, pl, cl, blocked, tr):
    """Row s of the traces from the slot's plan `pl` (:class:`~scc.records.Plan`), close `cl`
    (:class:`~scc.records.Close`) and link blocking ``blocked[s]`` (every "cc" and "world"
    field)."""
    for j in range(pl.phi.shape[0]):
        tr.phi[s, j] = pl.phi[j]
        tr.success[s, j] = cl.success[j]
        tr.blocked[s, j] = blocked[s, j]
        tr.symbols[s, j] = slot_symbols(pl.theta, j)
        tr.kappa[s, j] = pl.kappa[j]
        tr.u[s, j, 0] = cl.u[j, 0]
        tr.u[s, j, 1] = cl.u[j, 1]
        for c in range(2):
            tr.qc_diag[s, j, c] = pl.qc[j, c, c]
            tr.qo_diag[s, j, c] = pl.qo[j, c, c]
    for i in range(pl.gamma.shape[0]):
        tr.gamma[s, i] = pl.gamma[i]
    for m in range(pl.exp_mse.shape[0]):
        tr.exp_mse[s, m] = pl.exp_mse[m]


@numba.njit(**_INLINE)
def record_state(s, x, tr):
    """Row s of the true state ("truth": the batch engine only), x at the start of the slot."""
    for j in range(x.shape[0]):
        for c in range(6):
            tr.x[s, j, c] = x[j, c]


@numba.njit(**_INLINE)
def record_errors(s, err, pos, tr):
    """Row s of the referee's fields ("ue"): the UEs' realised ILS errors and the UAV_A's true
    position errors after the slot."""
    for m in range(err.shape[0]):
        tr.ils_err[s, m] = err[m]
    for j in range(pos.shape[0]):
        tr.pos_err[s, j] = pos[j]

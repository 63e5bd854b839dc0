"""The control centre's per-slot model work as one object, for the CC service of the SIL.

:class:`CcCore` owns the CC's state (x_bar, E of every UAV_A), the scheme, the slot records and
the run's :class:`~scc.tally.Tally`; the service only moves messages. Per slot:

    plan = core.plan(t, gains)                 # predict, schedule, allocate, E{MSE}  (cc_plan)
    ... publish plan.theta, collect the reports ...
    close = core.close(success, ranges, kin)   # estimate, command, advance, count   (cc_close)
    row = core.trace_row()                      # the slot's row of the run record (copies)

and at the end ``core.metrics(slots, seed, errors)``. The batch engine builds the same object
and runs its records through the same compiled functions in its loop, so both count with
:func:`scc.tally.count_plan` and write a slot's row with :func:`scc.trace.record_slot`.
"""
from __future__ import annotations

import numpy as np

from . import schemes, trace
from .config import Scenario, with_scheme
from .link_faults import SensingFaults
from .metrics import Metrics
from .records import CcModel, CcState, Close, Plan
from .schemes.params import SchemeParams, parameters
from .slot import cc_close, cc_plan
from .tally import Tally, count_plan, totals
from .world import World


class CcCore:
    """The CC of one run: state, scheme, records and tally (see the module docstring)."""

    def __init__(self, world: World, scheme: str | None = None,
                 scenario: Scenario | None = None, count_at: tuple[float, ...] = ()) -> None:
        """The CC of `scenario` (default: the world's) under `scheme` (default: its
        scheme.name); the world must be built from a scenario with the same geometry, radio
        and dynamics. `count_at`: further MSE_req thresholds to count the service failures at
        (:mod:`scc.tally`), only for a scheme that never reads MSE_req."""
        sc = world.scenario if scenario is None else scenario
        sc = sc if scheme is None else with_scheme(sc, scheme)
        self.world = world
        self.scenario: Scenario = sc
        self.spec: schemes.SchemeSpec = schemes.spec(sc.scheme.name)
        self.params: SchemeParams = parameters(sc, world)
        self.model: CcModel = CcModel.build(world, self.spec.controlled)
        self.state = CcState.initial(world.n_uav)
        if count_at and self.spec.reads_mse_req:
            raise ValueError(f"scheme {self.spec.name!r} reads MSE_req: its failures cannot be "
                             f"counted at other thresholds from one run")
        self.tally = Tally.zeros(world.n_uav, world.n_ue, tuple(count_at))
        self.last_plan = Plan.alloc(world, self.spec.lookahead)
        self.last_close = Close.alloc(world.n_uav)
        self._row = trace.allocate(1, world)
        self._row_record = trace.record(self._row)
        self._faults = SensingFaults(world)     # the trace's "blocked" (no seed: not random)
        self.slot = -1
        self._planned = False

    @property
    def name(self) -> str:
        return self.spec.name

    def plan(self, slot: int, gains: np.ndarray) -> Plan:
        """Slot `slot`'s decisions from the channel gains |h_i,t|^2 (one per UAV_B).

        The returned record is reused by the next slot: copy what must outlive it.
        """
        if slot != self.slot + 1 or self._planned:
            raise ValueError(f"CC: plan of slot {slot} after slot {self.slot}")
        gains = np.ascontiguousarray(gains, dtype=float)
        if gains.shape != (self.world.n_beacon,):
            raise ValueError(f"CC: {gains.shape} channel gains, expected {self.world.n_beacon}")
        cc_plan(slot, self.params, self.model, self.state, gains, self.last_plan)
        self.slot = slot
        self._planned = True
        return self.last_plan

    def close(self, success: np.ndarray, ranges: np.ndarray, kin: np.ndarray) -> Close:
        """End the planned slot: `success[j]` says whether UAV_A j's three reports arrived,
        `ranges[j]` (to its three UAV_B, in triple order) and `kin[j]` (v_x, v_y, a_x, a_y) are
        their contents. Estimates, commands (close.u), advances the prediction and counts the
        slot in the tally."""
        if not self._planned:
            raise ValueError(f"CC: close without a plan (after slot {self.slot})")
        cl = self.last_close
        cl.success[:] = np.asarray(success, dtype=np.bool_) & self.last_plan.phi
        cl.ranges[:] = ranges
        cl.kin[:] = kin
        cc_close(self.model, self.state, cl)
        count_plan(self.tally, self.last_plan, cl.success, self.model.mse_req)
        self._planned = False
        return cl

    def trace_row(self) -> dict[str, np.ndarray]:
        """The last slot's row of the run record (copies): the fields of
        :data:`scc.trace.CC_ROW`, in table order (no truth), written by
        :func:`scc.trace.record_slot` as the batch engine writes its rows."""
        blocked = self._faults.blocked(self.slot, 1)
        trace.record_slot(0, self.last_plan, self.last_close, blocked, self._row_record)
        return {k: self._row[k][0].copy() for k in trace.CC_ROW}

    def metrics(self, slots: int, seed: int, errors: dict | None = None,
                at: int | None = None) -> dict:
        """The run's metrics (the JSON of `scc sim`); `errors` and `at` (the k-th threshold of
        count_at) as in :func:`scc.tally.totals`."""
        t = totals(self.tally, slots, self.scenario.dynamics.slot_s, errors, at)
        return Metrics.from_totals(t, scheme=self.name, seed=seed, scenario=self.scenario.name).data

    def warm_up(self) -> None:
        """Run the compiled functions once on a scratch copy (loads the compiled code)."""
        scratch = CcCore(self.world, scenario=self.scenario)
        scratch.plan(0, np.ones(self.world.n_beacon))
        scratch.close(np.zeros(self.world.n_uav, np.bool_), np.zeros((self.world.n_uav, 3)),
                      np.zeros((self.world.n_uav, 4)))
        scratch.trace_row()

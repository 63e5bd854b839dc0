"""What a scenario must achieve: the ``expect:`` block of a scenario file, and its verdicts.

::

    expect:
      service_failure_rate: {max: 0.01}        # any key of metrics.json ...
      sil: {fleet: {failsafes: {min: 1}}}      # ... nested keys as nested mappings
      uav:
        4: {failsafes: {min: 1}, reengaged_within_s: 5, never_lost: true}
      ue:
        1: {max_expected_mse: {max: 100}}
      sil_equals_batch: true                   # link-only scenarios

A bound is a mapping of ``min`` and/or ``max`` (inclusive). ``--set expect.X.max=v`` changes one
like any other field. Per-UAV_A bounds read ``metrics.json`` -> ``sil.fleet.per_vehicle``
(``failsafes``, ``takeovers``, ``reengagements``, ``out_of_control_s``) and the run's trace
(``schedules``, ``successes`` of that UAV_A); ``never_lost`` holds when the CC never counted the
vehicle lost; ``reengaged_within_s: N`` holds when, for every event naming the UAV_A (or every
radio-wide event), the vehicle was back in the CC's control at most N s after the event's end
(or never left it). Per-UE bounds read the trace: ``max_expected_mse``, ``service_failure_rate``
(the share of slots whose E[MSE] exceeds MSE_req), ``max_position_error``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, model_validator

from .schema import Strict

METRIC_KEYS = ("slots", "scheduling_rate", "symbols_rate", "sensing_success_rate",
               "service_failure_rate", "max_expected_mse", "max_position_error",
               "rms_position_error", "blocklength_cap_hits", "schedules", "successes", "sil")
"""The keys of metrics.json an expectation may bound (``sil`` through its nested keys)."""


class Bound(Strict):
    """``min`` <= value <= ``max`` (either may be left out, not both)."""

    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _some(self):
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min {self.min:g} > max {self.max:g}")
        return self

    def holds(self, value: float) -> bool:
        return ((self.min is None or value >= self.min)
                and (self.max is None or value <= self.max))

    def __str__(self) -> str:
        parts = ([f">= {self.min:g}"] if self.min is not None else []) + \
                ([f"<= {self.max:g}"] if self.max is not None else [])
        return " and ".join(parts)


class UavExpect(Strict):
    failsafes: Bound | None = None
    takeovers: Bound | None = None
    reengagements: Bound | None = None
    out_of_control_s: Bound | None = None
    schedules: Bound | None = None
    successes: Bound | None = None
    never_lost: bool | None = None
    reengaged_within_s: float | None = Field(None, ge=0)


class UeExpect(Strict):
    max_expected_mse: Bound | None = None
    service_failure_rate: Bound | None = None
    max_position_error: Bound | None = None


def _is_bound(node: Any) -> bool:
    return isinstance(node, dict) and bool(node) and set(node) <= {"min", "max"}


def _flatten(node: Any, path: str, out: dict[str, Any]) -> None:
    """Dotted metric paths to their bounds; a mapping that is not a bound is descended."""
    if _is_bound(node) or not isinstance(node, dict):
        out[path] = node
        return
    for key, value in node.items():
        _flatten(value, f"{path}.{key}", out)


class Expect(Strict):
    """Every expectation of a scenario (see the module docstring)."""

    metrics: dict[str, Bound] = Field(default_factory=dict)
    uav: dict[int, UavExpect] = Field(default_factory=dict)
    ue: dict[int, UeExpect] = Field(default_factory=dict)
    sil_equals_batch: bool = False

    @model_validator(mode="before")
    @classmethod
    def _gather_metrics(cls, data: Any) -> Any:
        """Keys other than uav, ue and sil_equals_batch are metrics.json keys."""
        if not isinstance(data, dict):
            return data
        rest = {k: v for k, v in data.items() if k not in ("uav", "ue", "sil_equals_batch", "metrics")}
        unknown = sorted(str(k) for k in rest if k not in METRIC_KEYS)
        if unknown:
            raise ValueError(f"{unknown[0]}: not a key of metrics.json that can be bounded "
                             f"({', '.join(METRIC_KEYS)}) nor uav, ue, sil_equals_batch")
        flat: dict[str, Any] = dict(data.get("metrics", {}))
        for key, value in rest.items():
            _flatten(value, str(key), flat)
        out = {k: v for k, v in data.items() if k in ("uav", "ue", "sil_equals_batch")}
        out["metrics"] = flat
        return out

    def check_targets(self, n_uav: int, n_ue: int) -> None:
        for j in self.uav:
            if not 1 <= j <= n_uav:
                raise ValueError(f"expect.uav.{j}: UAV_A {j} does not exist (N_A = {n_uav})")
        for m in self.ue:
            if not 1 <= m <= n_ue:
                raise ValueError(f"expect.ue.{m}: UE {m} does not exist (M = {n_ue})")


@dataclass(frozen=True)
class Verdict:
    """One expectation against what the run measured."""

    name: str
    passed: bool
    measured: str
    bound: str

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name} = {self.measured}  (expected {self.bound})"


def metric_at(metrics: dict, path: str) -> Any:
    """The value at dotted ``path`` of metrics.json (None if absent)."""
    node: Any = metrics
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _bounded(name: str, value: Any, bound: Bound) -> Verdict:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return Verdict(name, False, "not measured" if value is None else repr(value), str(bound))
    return Verdict(name, bound.holds(float(value)), f"{value:g}", str(bound))


def _events_of(events, uav: int) -> list:
    """The mission events that act on UAV_A ``uav``: those naming it and the radio-wide ones."""
    return [ev for ev in events if ev.during == "mission"
            and (getattr(ev.body, "uav", None) == uav or ev.kind == "radio_blackout")]


def reengaged_within(intervals: list, events: list, run_end_s: float, within_s: float) -> tuple[bool, str]:
    """Every time out of control that overlaps an event (or the ``within_s`` after it) ended at
    most ``within_s`` after that event's end; (holds, what was measured)."""
    worst = 0.0
    for ev in events:
        end = ev.end_s(run_end_s)
        for start, stop in intervals:
            stop = run_end_s if stop is None else stop
            if start <= end + within_s and stop >= ev.at_s:
                worst = max(worst, stop - end)
    return worst <= within_s, f"{worst:g} s after the event's end"


def _uav_verdicts(j: int, want: UavExpect, metrics: dict, events: list, run_end_s: float) -> list[Verdict]:
    fleet = metric_at(metrics, f"sil.fleet.per_vehicle.{j}")
    per_uav = {row["uav"]: row for row in metrics.get("per_uav", [])}.get(j, {})
    out = []
    for name in ("failsafes", "takeovers", "reengagements", "out_of_control_s"):
        bound = getattr(want, name)
        if bound is not None:
            out.append(_bounded(f"uav {j} {name}", None if fleet is None else fleet.get(name), bound))
    for name in ("schedules", "successes"):
        bound = getattr(want, name)
        if bound is not None:
            out.append(_bounded(f"uav {j} {name}", per_uav.get(name), bound))
    if want.never_lost is not None:
        losses = None if fleet is None else fleet.get("losses")
        ok = losses is not None and (losses == 0) == want.never_lost
        out.append(Verdict(f"uav {j} never_lost", ok, "not measured" if losses is None
                           else f"lost {losses} time(s)", "never lost" if want.never_lost else "lost"))
    if want.reengaged_within_s is not None:
        intervals = None if fleet is None else fleet.get("out_of_control")
        name, bound = f"uav {j} reengaged_within_s", f"<= {want.reengaged_within_s:g} s"
        if intervals is None:
            out.append(Verdict(name, False, "not measured", bound))
        else:
            ok, measured = reengaged_within(intervals, _events_of(events, j), run_end_s,
                                            want.reengaged_within_s)
            out.append(Verdict(name, ok, measured, bound))
    return out


def _ue_verdicts(m: int, want: UeExpect, traces: dict | None, mse_req: float) -> list[Verdict]:
    col = m - 1
    values = {}
    if traces is not None:
        mse = traces["exp_mse"][:, col]
        values = {"max_expected_mse": float(mse.max()),
                  "service_failure_rate": float((mse > mse_req).mean()),
                  "max_position_error": float(traces["ils_err"][:, col].max())}
    return [_bounded(f"ue {m} {name}", values.get(name), getattr(want, name))
            for name in ("max_expected_mse", "service_failure_rate", "max_position_error")
            if getattr(want, name) is not None]


def equal_traces(sil: dict | None, batch: dict | None) -> Verdict:
    """The SIL's run record equals the batch engine's, field by field, exactly."""
    name = "sil_equals_batch"
    if sil is None or batch is None:
        return Verdict(name, False, "no traces", "every field equal")
    for key in sorted(set(sil) & set(batch)):
        a, b = sil[key], batch[key]
        if a.shape != b.shape:
            return Verdict(name, False, f"{key}: shape {a.shape} vs {b.shape}", "every field equal")
        if not np.array_equal(a, b):
            first = int(np.argwhere(a != b)[0][0])
            return Verdict(name, False, f"{key} differs from slot {first}", "every field equal")
    return Verdict(name, True, f"{len(set(sil) & set(batch))} fields equal", "every field equal")


def evaluate(expect: Expect, sc, metrics: dict, traces: dict | None,
             batch_traces: dict | None = None) -> list[Verdict]:
    """Every expectation of ``expect`` against a run of scenario ``sc``."""
    run_end_s = metrics.get("slots", sc.slots) * sc.dynamics.slot_s
    out = [_bounded(path, metric_at(metrics, path), bound) for path, bound in expect.metrics.items()]
    for j, want in sorted(expect.uav.items()):
        out += _uav_verdicts(j, want, metrics, sc.events, run_end_s)
    for m, want in sorted(expect.ue.items()):
        out += _ue_verdicts(m, want, traces, sc.positioning.mse_req_m2)
    if expect.sil_equals_batch:
        out.append(equal_traces(traces, batch_traces))
    return out

"""Runs on one set of draws (scc.engine.run_many) and the reproduction's groups of them
(scc.reproduce.sharing.group_units): every member is exactly its own run, whatever it differs
in (scheme, lambda, P_req, MSE_req, discretisation, thresholds counted), and only runs that draw
the same numbers (seed, slots, stream layout) are grouped."""
from __future__ import annotations

import concurrent.futures as cf
import io
import json
from dataclasses import replace

import numpy as np
import pytest

from scc import engine, trace
from scc.config import load_scenario
from scc.reproduce.experiments import Budget, Experiment, plan, scenario_seeds
from scc.reproduce.progress import Lane, Progress
from scc.reproduce.runner import DEFAULT_CONFIGS, RunSummary, Scheduler
from scc.reproduce.store import Store
from scc.reproduce.units import BATCH, DrawGroup, Unit, unit_cost_s
from scc.reproduce.workers import run_unit
from scc.reproduce.sharing import DRAW_GROUP, group_units, parts_of, plan_units
from tests.conftest import CONFIGS

SLOTS = 3000


def _paper(*overrides: str):
    return load_scenario(CONFIGS / "paper.yaml", list(overrides))


MEMBERS = [
    ("proposed", ()),
    ("proposed", ("scheme.scaling_factor=0.5", "scheme.success_rate=0.7")),
    ("proposed", ("dynamics.discretisation=paper",)),
    ("optimized", ("positioning.mse_req_m2=16",)),
    ("continuous", ()),
    ("none", ()),
]


def test_each_member_of_a_shared_run_is_its_own_run_key_for_key():
    """Six runs that differ in scheme, lambda x P_req, discretisation and MSE_req: the same
    metrics as six runs of their own, also over several chunks (a kernel that wrote into the
    draws, or a member given another chunk's numbers, would make a later member differ)."""
    members = [engine.Member(_paper(*o), s) for s, o in MEMBERS]
    together = engine.run_many(members, SLOTS, 4, chunk=700)
    alone = [engine.run(_paper(*o), slots=SLOTS, seed=4, scheme=s, chunk=700) for s, o in MEMBERS]
    for (s, o), t, a in zip(MEMBERS, together, alone):
        assert t.metrics.data == a.metrics.data, (s, o)
    rates = {t.metrics.data["symbols_rate"] for t in together}
    assert len(rates) == len(MEMBERS)          # they really are six different runs


def test_shared_draws_keep_traces_and_thresholds_of_each_member():
    """With traces, each member's traces are its own run's bit for bit; a member counted at
    other thresholds gets its own run's metrics at each."""
    a, b = _paper(), _paper("scheme.scaling_factor=0.6")
    together = engine.run_many([engine.Member(a, "proposed"),
                                engine.Member(b, "periodic", count_at=(9.0, 64.0))],
                               400, 7, traces=True)
    own_a = engine.run(a, slots=400, seed=7, scheme="proposed", traces=True)
    own_b = engine.run(b, slots=400, seed=7, scheme="periodic", traces=True, count_at=(9.0, 64.0))
    for got, own in ((together[0], own_a), (together[1], own_b)):
        for k in trace.ALL:
            np.testing.assert_array_equal(got.traces[k], own.traces[k], err_msg=k)
    assert [m.data for m in together[1].metrics_at] == [m.data for m in own_b.metrics_at]
    assert together[1].metrics_at[0].data != together[1].metrics_at[1].data


def test_runs_of_another_stream_layout_cannot_share_draws():
    fewer_ues = _paper("geometry.ue_count=10")
    with pytest.raises(ValueError, match="cannot share the draws"):
        engine.run_many([engine.Member(_paper()), engine.Member(fewer_ues)], 10, 1)


def test_progress_is_reported_once_per_chunk_for_the_whole_group():
    calls = []
    engine.run_many([engine.Member(_paper()), engine.Member(_paper(), "periodic")], 250, 1,
                    chunk=100, progress=lambda done, n: calls.append((done, n)))
    assert calls == [(100, 250), (200, 250), (250, 250)]


def _default_units():
    exps = plan(Budget.for_mode(False), scenario_seeds(DEFAULT_CONFIGS))
    configs = {e.name: e.resolved_config(DEFAULT_CONFIGS) for e in exps}
    return plan_units(exps, configs, DEFAULT_CONFIGS)


def _draws_of(u: Unit) -> tuple:
    g = u.config["geometry"]
    return (u.seed, u.slots, len(g["hovering_points_m"]), g["beacon_count"], g["ue_count"])


def test_the_default_plan_groups_only_units_that_draw_the_same_numbers():
    """Every unit runs exactly once and in plan order; a group holds 2..DRAW_GROUP batch units
    without traces of one seed, slots and layout; SIL and traced units run alone; the sweeps'
    chunks are nearly all grouped."""
    units = _default_units()
    items = group_units(units)
    flat = [m for it in items for m in (it.members if isinstance(it, DrawGroup) else (it,))]
    assert sorted(map(id, flat)) == sorted(map(id, units))
    firsts = [it.members[0] if isinstance(it, DrawGroup) else it for it in items]
    order = {id(u): k for k, u in enumerate(units)}
    assert [order[id(u)] for u in firsts] == sorted(order[id(u)] for u in firsts)
    groups = [it for it in items if isinstance(it, DrawGroup)]
    for g in groups:
        assert 2 <= len(g.members) <= DRAW_GROUP
        assert len({_draws_of(u) for u in g.members}) == 1
        assert all(u.producer == BATCH and not u.series for u in g.members)
    sweep_chunks = [u for u in units if u.slots == 250_000 and not u.series]
    grouped = sum(len(g.members) for g in groups if g.members[0].slots == 250_000)
    assert grouped >= len(sweep_chunks) - 4 * DRAW_GROUP   # at most one partial group per seed
    assert len(items) < len(units) - 200


def test_a_group_gives_each_member_what_its_own_unit_gives():
    """A group of tiny units (a proposed point, its printed-B variant, an optimized point, a
    periodic pair counted at two thresholds): run_unit of the group, taken apart by parts_of,
    equals each unit run alone, part for part, with the group's wall time shared out."""
    budget = Budget(sweep_slots=1200, chunk_slots=600, long_slots=600)
    want = {"fig12b_lam050_p070", "fig12b_lam050_p070__printedB", "fig12a_optimized_r02",
            "fig12a_periodic_r02", "fig12a_periodic_r12"}
    exps = [e for e in plan(budget, scenario_seeds(DEFAULT_CONFIGS)) if e.name in want]
    assert {e.name for e in exps} == want
    configs = {e.name: e.resolved_config(DEFAULT_CONFIGS) for e in exps}
    units = plan_units(exps, configs, DEFAULT_CONFIGS)
    items = group_units(units)
    groups = [it for it in items if isinstance(it, DrawGroup)]
    assert len(groups) == 2 and all(len(g.members) == 4 for g in groups)   # one per chunk seed
    for g in groups:
        out = run_unit(g)
        got = parts_of(g, out)
        alone = [p for u in g.members for p in parts_of(u, run_unit(u))]
        assert [(n, i) for n, i, _ in got] == [(n, i) for n, i, _ in alone]
        for (name, _, part), (_, _, own) in zip(got, alone):
            assert part["metrics"] == own["metrics"], name
        assert sum(p["wall_s"] for _, _, p in got) == pytest.approx(out["wall_s"])
        assert {n for n, _, _ in got} == want


def test_a_group_of_one_stays_a_unit_and_a_lone_chunk_is_not_grouped():
    u = Experiment("a", "Fig", "paper", (), "proposed", 10, (1,), False).units(DEFAULT_CONFIGS)[0]
    other_seed = replace(u, experiment="b", seed=2, config={**u.config, "seed": 2})
    traced = replace(u, experiment="c", series=True)
    items = group_units([u, other_seed, traced])
    assert items == [u, other_seed, traced]
    twin = replace(u, experiment="d")
    assert group_units([u, twin, traced]) == [DrawGroup((u, twin)), traced]
    assert json.dumps(DrawGroup((u, twin)).serves) == '["a", "d"]'


class _Threads:
    """The runner's Executor protocol on one thread (where the units run is not what the
    scheduler's failure handling under test depends on)."""

    workers = 1

    def __init__(self) -> None:
        self._pool = cf.ThreadPoolExecutor(1)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def close(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=True, cancel_futures=cancel)


def test_a_failing_member_of_a_group_fails_alone(tmp_path):
    """A group whose one member the batch engine refuses (a SIL-only event) fails as a group;
    its members then run again one by one, so only that member's experiment fails, named with
    its reason, and the other's result is its own run's."""
    good = Experiment("good", "Fig", "paper", (), "proposed", 300, (1,), False)
    bad = Experiment("bad", "Fig", "paper", ("events=[{at_s: 1, vehicle_crash: {uav: 1}}]",),
                     "proposed", 300, (1,), False)
    exps = [good, bad]
    configs = {e.name: e.resolved_config(DEFAULT_CONFIGS) for e in exps}
    units = group_units(plan_units(exps, configs, DEFAULT_CONFIGS))
    assert len(units) == 1 and isinstance(units[0], DrawGroup)
    store = Store(tmp_path)
    store.make_dirs()
    log = io.StringIO()
    progress = Progress(lanes={BATCH: Lane(unit_cost_s(units[0]), 1)}, n_experiments=2,
                        stream=log)
    summary = RunSummary(planned=["good", "bad"])
    Scheduler(exps, units, configs, store, progress, summary).run(_Threads)
    assert summary.finished == ["good"], log.getvalue()
    assert list(summary.failed) == ["bad"] and "vehicle_crash" in summary.failed["bad"]
    assert "they run again alone" in log.getvalue()
    assert store.load_result("good")["metrics"] == run_unit(units[0].members[0])["metrics"]
    lane = progress.lanes[BATCH]
    assert lane.done_cost == pytest.approx(lane.total_cost)     # the bar ends full, not beyond

"""One run counted at several MSE_req thresholds (scc.tally's count_at) and the reproduction's
sweep points that share it (scc.reproduce.sharing): the counts are a strict ``>``, each
threshold's metrics are exactly what a run at that MSE_req gives, only the schemes that never
read MSE_req share, and the runner hands each experiment its own threshold's metrics."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scc import engine
from scc.config import load_scenario
from scc.records import Plan
from scc.reproduce.experiments import Budget, Experiment, plan, scenario_seeds
from scc.reproduce.runner import DEFAULT_CONFIGS
from scc.reproduce.sharing import family_key, parts_of, plan_units
from scc.tally import Tally, count_plan, totals
from scc.world import World

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"


def _paper(mse_req: float):
    return load_scenario(PAPER, [f"positioning.mse_req_m2={mse_req}"])


def test_failures_at_each_threshold_are_a_strict_excess(paper_world: World):
    """Hand-set E{MSE}: a UE fails at a threshold only if its E{MSE} is strictly above it (as
    at the scenario's own MSE_req), and each threshold keeps its own row."""
    w = paper_world
    pl = Plan.alloc(w)
    ty = Tally.zeros(w.n_uav, w.n_ue, count_at=(4.0, 9.0, 100.0))
    exp = np.zeros(w.n_ue)
    exp[:4] = [3.0, 4.0, 9.0, 50.0]
    pl.exp_mse[:] = exp
    count_plan(ty, pl, np.zeros(w.n_uav, np.bool_), 9.0)
    assert ty.failures[:4].tolist() == [0, 0, 0, 1]            # > 9 only
    assert ty.failures_at[0, :4].tolist() == [0, 0, 1, 1]      # > 4
    assert ty.failures_at[1, :4].tolist() == [0, 0, 0, 1]      # > 9
    assert ty.failures_at[2, :4].tolist() == [0, 0, 0, 0]      # > 100
    assert ty.failures_at[:, 4:].sum() == 0
    count_plan(ty, pl, np.zeros(w.n_uav, np.bool_), 9.0)
    assert ty.failures_at[0, :4].tolist() == [0, 0, 2, 2]
    t = totals(ty, 2, 1.0, at=0)
    assert t.failures_per_ue[:4].tolist() == [0, 0, 2, 2]
    assert totals(ty, 2, 1.0).failures_per_ue[:4].tolist() == [0, 0, 0, 2]


@pytest.mark.parametrize("scheme", ["continuous", "periodic", "none"])
def test_one_run_counted_at_other_thresholds_is_each_thresholds_own_run(scheme):
    """For a scheme that never reads MSE_req, the metrics at count_at[k] equal a run of the
    scenario at that MSE_req, key for key (failures included, and they differ across k)."""
    thresholds = (9.0, 64.0, 144.0)
    shared = engine.run(_paper(4.0), slots=1500, seed=5, scheme=scheme, count_at=thresholds)
    rates = []
    for k, mse in enumerate(thresholds):
        own = engine.run(_paper(mse), slots=1500, seed=5, scheme=scheme).metrics.data
        assert shared.metrics_at[k].data == own
        rates.append(own["service_failure_rate"])
    assert rates == sorted(rates, reverse=True)
    if scheme == "periodic":
        assert rates[0] > rates[2]          # the thresholds were not all counted alike


@pytest.mark.parametrize("scheme", ["proposed", "optimized"])
def test_a_scheme_that_reads_mse_req_refuses_other_thresholds(scheme):
    with pytest.raises(ValueError, match="reads MSE_req"):
        engine.run(_paper(100.0), slots=10, scheme=scheme, count_at=(4.0,))


def _experiments():
    """The default budget's plan (at --quick the Fig. 8 long run has the sweep's slots and
    seed, so the continuous one joins its sweep's run too)."""
    return plan(Budget.for_mode(False), scenario_seeds(DEFAULT_CONFIGS))


def test_the_mse_sweeps_of_the_schemes_that_ignore_mse_req_share_one_run():
    """Default plan: continuous and periodic sweeps (and their printed-B pair) run once each;
    the proposed sweep and the lambda x P_req grid run their own points except the one they
    have in common (the paper's MSE_req, lambda and P_req); the traced and SIL runs their own."""
    exps = _experiments()
    configs = {e.name: e.resolved_config(DEFAULT_CONFIGS) for e in exps}
    units = plan_units(exps, configs, DEFAULT_CONFIGS)
    shared = {u.experiment: u for u in units if u.serves}
    by_lead = {name: u.serves for name, u in shared.items()}
    assert by_lead["fig12a_continuous_r02"] == tuple(f"fig12a_continuous_r{r:02d}"
                                                     for r in range(2, 13))
    assert by_lead["fig12a_periodic_r02"] == tuple(f"fig12a_periodic_r{r:02d}"
                                                   for r in range(2, 13))
    assert by_lead["fig12a_periodic_r02__printedB"] == ("fig12a_periodic_r02__printedB",
                                                        "fig12a_periodic_r12__printedB")
    assert by_lead["fig12a_proposed_r10"] == ("fig12a_proposed_r10", "fig12b_lam080_p095")
    assert len(shared) == 5
    u = shared["fig12a_continuous_r02"]
    assert u.count_at == tuple(float(r * r) for r in range(2, 13))
    assert shared["fig12a_proposed_r10"].count_at == ()     # proposed reads MSE_req
    # every other experiment runs as its own units, and nothing runs twice
    run_names = {u.experiment for u in units}
    served = {n for s in by_lead.values() for n in s}
    assert served | run_names == {e.name for e in exps}
    assert not (served - set(by_lead)) & run_names
    assert all(family_key(e, configs[e.name]) is None for e in exps if e.series)


def test_a_scheme_that_reads_mse_req_shares_only_an_identical_scenario():
    """Two proposed points that differ only in MSE_req never share; the same point under
    two names does, and so does a continuous pair that differs only in MSE_req."""
    def key(scheme, overrides):
        exp = Experiment("x", "Fig", "paper", overrides, scheme, 10, (1,), False)
        return family_key(exp, exp.resolved_config(DEFAULT_CONFIGS))
    at = "positioning.mse_req_m2="
    assert key("proposed", (at + "100",)) == key("proposed", ("scheme.scaling_factor=0.8",))
    assert key("proposed", (at + "100",)) != key("proposed", (at + "81",))
    assert key("optimized", (at + "100",)) != key("proposed", (at + "100",))
    assert key("continuous", (at + "100",)) == key("continuous", (at + "81",))
    assert key("continuous", (at + "100",)) != key("continuous", ("scheme.success_rate=0.9",))


def test_a_lone_member_runs_its_own_units():
    """With --only one point of a shared sweep, that point runs alone (no count_at)."""
    exps = [e for e in _experiments() if e.name == "fig12a_periodic_r07"]
    configs = {e.name: e.resolved_config(DEFAULT_CONFIGS) for e in exps}
    units = plan_units(exps, configs, DEFAULT_CONFIGS)
    assert len(units) == len(exps[0].seeds) == 4
    assert all(u.serves == () and u.count_at == () for u in units)


def test_parts_of_a_shared_run_give_each_experiment_its_thresholds_metrics():
    exp = Experiment("a", "Fig", "paper", (), "periodic", 10, (1,), False)
    unit = exp.units(DEFAULT_CONFIGS)[0]
    from dataclasses import replace
    unit = replace(unit, count_at=(4.0, 9.0), serves=("a", "b"))
    out = {"metrics": {"m": 0}, "metrics_at": [{"m": 4}, {"m": 9}], "wall_s": 2.0,
           "serving": [[1]]}
    parts = {name: part for name, _, part in parts_of(unit, out)}
    assert parts["a"]["metrics"] == {"m": 4} and parts["b"]["metrics"] == {"m": 9}
    assert parts["a"]["wall_s"] == parts["b"]["wall_s"] == 1.0
    assert "metrics_at" not in parts["b"]
    assert parts["b"]["shared_run"] == {"run": "a", "experiments": ["a", "b"]}


def test_parts_of_an_identical_pair_give_each_the_runs_own_metrics():
    exp = Experiment("a", "Fig", "paper", (), "proposed", 10, (1,), False)
    from dataclasses import replace
    unit = replace(exp.units(DEFAULT_CONFIGS)[0], serves=("a", "b"))
    out = {"metrics": {"m": 7}, "wall_s": 3.0, "serving": [[1]]}
    parts = {name: part for name, _, part in parts_of(unit, out)}
    assert parts["a"]["metrics"] == parts["b"]["metrics"] == {"m": 7}
    assert parts["a"]["wall_s"] == 1.5

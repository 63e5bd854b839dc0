"""The paper's qualitative results on the seeded scenarios (Sec. V-A to V-C)."""
import numpy as np

from scc import engine
from scc.config import load_scenario
from tests.conftest import CONFIGS


def first_exceed(res, req):
    over = (res.traces["exp_mse"] > req).any(axis=1)
    return int(np.argmax(over)) if over.any() else None


def test_conventional_fails_early_proposed_never(paper, paper_world):
    req = paper.positioning.mse_req_m2
    none = engine.run(paper, scheme="none", traces=True, world=paper_world)
    t = first_exceed(none, req)
    assert t is not None and t < 20
    prop = engine.run(paper, scheme="proposed", traces=True, world=paper_world)
    assert prop.metrics["slots"] == 60
    assert first_exceed(prop, req) is None
    assert prop.metrics["max_expected_mse"] <= req


def test_proposed_clean_for_most_seeds(paper, paper_world):
    """Not a property of one lucky seed: most 60-slot runs never exceed MSE_req."""
    clean = [engine.run(paper, seed=s, world=paper_world).metrics["service_failure_rate"] == 0
             for s in range(10, 30)]
    assert sum(clean) >= 16


def test_proposed_saves_resources_against_continuous(paper, paper_world):
    prop = engine.run(paper, slots=2000, scheme="proposed", world=paper_world).metrics
    cont = engine.run(paper, slots=2000, scheme="continuous", world=paper_world).metrics
    assert prop["scheduling_rate"] <= 0.25 * cont["scheduling_rate"]
    assert prop["symbols_rate"] <= 0.25 * cont["symbols_rate"]
    assert prop["service_failure_rate"] <= 0.01
    assert 0.12 < prop["scheduling_rate"] < 0.2          # MODEL_NOTES: every 6-7 slots


def test_link_blocking_proposed_vs_periodic():
    sc = load_scenario(CONFIGS / "link_blocking.yaml")
    w = engine.World.build(sc)
    prop = engine.run(sc, scheme="proposed", world=w).metrics
    per = engine.run(sc, scheme="periodic", world=w).metrics
    assert prop["service_failure_rate"] <= per["service_failure_rate"] / 3
    assert per["service_failure_rate"] > 0


def test_blocked_links_never_deliver():
    sc = load_scenario(CONFIGS / "link_blocking.yaml")
    res = engine.run(sc, scheme="continuous", traces=True)
    blocked = res.traces["blocked"]
    assert blocked[:, 3].sum() == 10 and blocked[:, 5].sum() == 6 and blocked[:, 6].sum() == 5
    assert not (res.traces["success"] & blocked).any()
    assert res.traces["phi"][blocked].all()


def test_low_success_periodic_fails_more():
    sc = load_scenario(CONFIGS / "low_success.yaml")
    w = engine.World.build(sc)
    prop = engine.run(sc, scheme="proposed", world=w).metrics
    per = engine.run(sc, scheme="periodic", world=w).metrics
    assert prop["service_failure_rate"] < per["service_failure_rate"]


def test_seeds_repeat_exactly_and_differ(paper, paper_world):
    a = engine.run(paper, slots=500, seed=4, world=paper_world).metrics.data
    b = engine.run(paper, slots=500, seed=4, world=paper_world).metrics.data
    c = engine.run(paper, slots=500, seed=5, world=paper_world).metrics.data
    assert a == b and a != c


def test_chunking_does_not_change_results(paper, paper_world):
    a = engine.run(paper, slots=700, chunk=4096, world=paper_world, traces=True)
    b = engine.run(paper, slots=700, chunk=97, world=paper_world, traces=True)
    assert a.metrics.data == b.metrics.data
    np.testing.assert_array_equal(a.traces["x"], b.traces["x"])

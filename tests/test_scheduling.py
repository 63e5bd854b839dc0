"""Scheduling rule (eq. 50-51), the benchmark schemes and the scheme registry."""
import numpy as np
import pytest

from scc import schemes
from scc.cc_core import CcCore
from scc.models.scheduling import kappa


def test_kappa_is_max_gap_over_served_ues():
    h = np.array([[1.0, 0.0], [0.0, 1.0]])
    sig2 = np.array([10.0, 30.0])
    qo = np.diag([7.0, 20.0])
    # gaps: 7 - 0.64*10 = 0.6, 20 - 0.64*30 = 0.8
    assert abs(kappa(h, sig2, 0.64, qo) - 0.8) < 1e-12
    assert kappa(h[:0], sig2[:0], 0.64, qo) == -np.inf


def schedule(world, name, t, kap):
    """phi of scheme `name` in slot t for the given kappa (the scheme's own plan)."""
    core = CcCore(world, name)
    pl = core.last_plan
    pl.kappa[:] = kap
    pl.gamma[:] = world.mean_snr
    schemes.get(name).plan(t, core.params, core.model, core.state, pl)
    return pl.phi.copy()


def test_benchmark_schedules(paper_world):
    n = paper_world.n_uav
    kap = np.where(np.arange(n) % 2 == 0, 0.0, -1e-9)      # kappa = 0 schedules (eq. 51)
    np.testing.assert_array_equal(schedule(paper_world, "proposed", 5, kap), kap >= 0)
    assert schedule(paper_world, "continuous", 3, -np.ones(n)).all()
    per = [t for t in range(30) if schedule(paper_world, "periodic", t, np.ones(n)).all()]
    assert per == [0, 7, 14, 21, 28]
    assert not any(schedule(paper_world, "none", t, np.ones(n)).any() for t in range(10))


def test_registry_and_config_validation(paper):
    from scc.config import ConfigError, load_scenario
    from tests.conftest import CONFIGS
    assert set(schemes.names()) >= {"proposed", "continuous", "periodic", "none"}
    assert [schemes.code(n) for n in schemes.names()] == list(range(len(schemes.names())))
    assert not schemes.spec("none").controlled and schemes.spec("proposed").controlled
    with pytest.raises(ConfigError, match="scheme.name.*unknown scheme 'bogus'"):
        load_scenario(CONFIGS / "paper.yaml", ["scheme.name=bogus"])
    with pytest.raises(ConfigError, match="options.foo: not an option of scheme 'proposed'"):
        load_scenario(CONFIGS / "paper.yaml", ["scheme.options={foo: 1}"])


def test_a_scheme_s_options_reach_its_kernel_in_registry_order(paper_world):
    """sp.values holds the scheme's options in its registry entry's order, which is the order
    the scheme's kernel reads them in (optimized: defer, early, max success rate)."""
    from scc.config import scenario_from_dict, with_scheme
    from scc.schemes import optimized
    data = with_scheme(paper_world.scenario, "optimized").model_dump(mode="json")
    data["scheme"]["options"] = {"max_success_rate": 0.99, "defer_cost_ratio": 2.0}
    core = CcCore(paper_world, scenario=scenario_from_dict(data))
    values = core.params.values
    assert values[optimized.DEFER_COST_RATIO] == 2.0
    default = schemes.spec("optimized").options["early_cost_ratio"]
    assert values[optimized.EARLY_COST_RATIO] == default == 0.8
    assert values[optimized.MAX_SUCCESS_RATE] == 0.99
    assert core.params.lookahead == 3 and core.last_plan.ahead.shape == (paper_world.n_uav, 4)
    assert all(callable(schemes.get(n).plan) for n in schemes.names())
    with pytest.raises(ValueError, match="unknown scheme 'bogus'; registered: proposed"):
        schemes.get("bogus")

"""`scc reproduce --quick`: the paper's qualitative claims (Sec. V) hold in what it produces,
the outputs exist, --resume skips finished experiments, and the same sweep code path runs on a
Dask cluster. Never pixels: the assertions read results/*.json and report.md."""
from __future__ import annotations

import argparse
import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest

from scc.config import load_scenario
from scc.reproduce import analysis as an
from scc.reproduce.chunks import combine_rates
from scc.reproduce.experiments import SWEEP_RMSE_M, Budget, lp_name, mse_name, plan, scenario_seeds
from scc.reproduce.units import Unit
from scc.reproduce.workers import run_unit
from scc.reproduce.runner import DEFAULT_CONFIGS, RunOptions, main, run
from scc.reproduce.store import Store
from scc.reproduce.variants import side_by_side

ROOT = Path(__file__).resolve().parents[1]
FIGURES = [f"fig{n:02d}.png" for n in range(5, 15)]
CLUSTER_SIZE = 20   # UE-slot failures come in episodes (one excursion, several slots and UEs)


def _args(out: Path, **kw) -> argparse.Namespace:
    base = {"out": str(out), "quick": True, "workers": 2, "cluster": None, "resume": False}
    base.update(kw)
    return argparse.Namespace(**base)


def _main_captured(args: argparse.Namespace) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(args)
    return rc, err.getvalue()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One --quick reproduction (10^4-slot sweeps, SIL for Fig. 11) shared by the tests."""
    out = tmp_path_factory.mktemp("reproduce") / "out"
    rc, log = _main_captured(_args(out))
    store = Store(out)
    exps = plan(Budget.for_mode(True), scenario_seeds(DEFAULT_CONFIGS))
    return {"rc": rc, "log": log, "out": out, "results": store.load_all(exps), "plan": exps}


def _metric(results: dict, name: str, key: str) -> float:
    return results[name]["metrics"][key]


def _slack(a: float, b: float, slots: int, n_ue: int = 15) -> float:
    """3 sigma of a difference of two failure rates counted in episodes of ~CLUSTER_SIZE."""
    return 3 * math.sqrt(CLUSTER_SIZE * (a + b) / (slots * n_ue)) + 1.0 / (slots * n_ue)


def test_quick_run_finishes_every_experiment(quick):
    assert quick["rc"] == 0, quick["log"]
    assert set(quick["results"]) == {e.name for e in quick["plan"]}
    finished = [ln for ln in quick["log"].splitlines() if ln.startswith("[")]
    assert len(finished) == len(quick["plan"])              # one progress line per experiment
    assert "ETA" in finished[0]


def test_figures_report_and_configs_exist(quick):
    out = quick["out"]
    for name in FIGURES:
        assert (out / "figures" / name).stat().st_size > 10_000, name
    report = (out / "report.md").read_text()
    for section in ("## Headline numbers", "## Where the paper contradicts itself",
                    "## Which model choice explains what"):
        assert section in report, section
    assert "| Fig. 11 | [fig11.png](figures/fig11.png) | SIL (lockstep)" in report
    assert "the SIL and the batch engine agree" in report
    for exp in quick["plan"]:
        sc = load_scenario(out / "configs" / f"{exp.name}.yaml")      # resolved, loadable
        assert sc.slots == exp.slots and sc.seed == exp.seeds[0]


def test_conventional_system_exceeds_requirement_within_20_s(quick):
    """Sec. V-A, Fig. 5c: without sensing and control UE 1's E[MSE] breaks MSE_req early."""
    res = quick["results"]["fig05_conventional"]
    req = res["config"]["positioning"]["mse_req_m2"]
    t = an.first_exceed_s(an.series(res, "exp_mse")[:, 0], req)
    assert t is not None and t <= 20
    prop = quick["results"]["fig06_proposed"]
    assert an.series(prop, "exp_mse")[:, 0].max() <= req        # Fig. 6c: the proposed meets it


def test_failure_rate_falls_as_mse_req_grows_and_beats_periodic(quick):
    """Fig. 12a: proposed failure rate non-increasing in MSE_req (within slack), <= periodic."""
    r = quick["results"]
    f = [_metric(r, mse_name("proposed", m), "service_failure_rate") for m in SWEEP_RMSE_M]
    per = [_metric(r, mse_name("periodic", m), "service_failure_rate") for m in SWEEP_RMSE_M]
    slots = r[mse_name("proposed", 2)]["slots"]
    for a, b in zip(f, f[1:]):
        assert b <= a + _slack(a, b, slots), f
    assert f[-1] < f[0] / 10
    for ours, theirs in zip(f, per):
        assert ours <= theirs


def test_scheduling_falls_as_mse_req_grows_and_stays_below_continuous(quick):
    """Fig. 13a: proposed scheduling falls with MSE_req; never above the continuous scheme."""
    r = quick["results"]
    s = [_metric(r, mse_name("proposed", m), "scheduling_rate") for m in SWEEP_RMSE_M]
    cont = [_metric(r, mse_name("continuous", m), "scheduling_rate") for m in SWEEP_RMSE_M]
    for a, b in zip(s, s[1:]):
        assert b <= a + 0.01, s
    assert s[-1] < 0.5 * s[0]
    for ours, theirs in zip(s, cont):
        assert ours <= theirs + 1e-12


def test_lambda_and_p_req_corners(quick):
    """Fig. 13b: scheduling falls as lambda and P_req grow; Fig. 12b: failures grow with lambda
    and fall with P_req."""
    r = quick["results"]
    assert (_metric(r, lp_name(0.5, 0.70), "scheduling_rate")
            > _metric(r, lp_name(1.0, 0.95), "scheduling_rate"))
    assert (_metric(r, lp_name(0.5, 0.95), "service_failure_rate")
            < _metric(r, lp_name(1.0, 0.70), "service_failure_rate"))


def test_link_blocking_through_the_sil(quick):
    """Fig. 11e (SIL in lockstep): proposed mean per-UE failure rate <= periodic's / 3, and the
    SIL agrees with the batch engine on schedule, outcomes, E[MSE] and failure rates."""
    r = quick["results"]
    per, prop = r["fig11_periodic_sil"], r["fig11_proposed_sil"]
    assert per["producer"] == prop["producer"] == "SIL (lockstep)"
    assert (np.mean(prop["metrics"]["service_failure_rate_per_ue"])
            <= np.mean(per["metrics"]["service_failure_rate_per_ue"]) / 3)
    for scheme in ("periodic", "proposed"):
        ag = an.sil_agreement(r[f"fig11_{scheme}_batch"], r[f"fig11_{scheme}_sil"])
        assert ag.agrees, ag
        assert (Path(r[f"fig11_{scheme}_sil"]["sil_out"]) / "traces.npz").exists()


def test_resume_skips_finished_experiments(quick):
    """--resume reruns only the result that is missing (as after an interrupted run) and
    leaves every other result as it was."""
    out = quick["out"]
    results = out / "results"
    before = {p.name: p.stat().st_mtime_ns for p in results.glob("*.json")}
    n = len(quick["plan"])
    (results / "fig05_conventional.json").unlink()
    rc, log = _main_captured(_args(out, resume=True))
    assert rc == 0
    assert f"resume: {n - 1} of {n} experiments already finished" in log
    assert "fig05_conventional:" in log
    after = {p.name: p.stat().st_mtime_ns for p in results.glob("*.json")}
    assert set(after) == set(before)
    assert all(after[k] == v for k, v in before.items() if k != "fig05_conventional.json")


def test_combine_rates_sums_chunk_counts():
    base = {"scheme": "proposed", "scenario": "paper", "max_expected_mse": 1.0,
            "max_position_error": 2.0, "blocklength_cap_hits": 1, "sensing_success_rate": 1.0}

    def part(slots, sched, sym_rate, fail, rms, seed):
        return dict(base, slots=slots, seed=seed, rms_position_error=rms,
                    service_failure_rate_per_ue=[fail, 0.0],
                    per_uav=[{"uav": 1, "schedules": sched, "successes": sched,
                              "symbols_rate": sym_rate, "scheduling_rate": sched / slots}])
    c = combine_rates([part(100, 10, 30.0, 0.1, 1.0, 2), part(300, 60, 50.0, 0.0, 3.0, 3)])
    assert c["slots"] == 400 and c["seed"] == [2, 3]
    assert c["scheduling_rate"] == pytest.approx(70 / 400)
    assert c["symbols_rate"] == pytest.approx((30 * 100 + 50 * 300) / 400)
    assert c["service_failure_rate_per_ue"] == pytest.approx([10 / 400, 0.0])
    assert c["service_failure_rate"] == pytest.approx(10 / 800)
    assert c["rms_position_error"] == pytest.approx(math.sqrt((100 + 9 * 300) / 400))
    assert c["blocklength_cap_hits"] == 2


def test_tiny_sweep_on_a_local_dask_cluster(tmp_path):
    """The sweep units run on Dask workers through the same code path, chunked, and give the
    same numbers as running the units here."""
    from dask.distributed import LocalCluster
    budget = Budget(sweep_slots=2000, chunk_slots=1000, long_slots=1000)
    only = ("fig12a_proposed_r10", "fig12b_lam100_p095")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        opts = RunOptions(out=tmp_path, cluster=cluster.scheduler_address, only=only,
                          budget=budget, outputs=False)
        err = io.StringIO()
        summary = run(opts, stream=err)
    assert summary.failed == {} and sorted(summary.finished) == sorted(only), err.getvalue()
    assert "Dask cluster" in err.getvalue()
    store = Store(tmp_path)
    exps = [e for e in plan(budget, scenario_seeds(DEFAULT_CONFIGS)) if e.name in only]
    for exp in exps:
        res = store.load_result(exp.name)
        assert res["seeds"] == [2, 3] and len(res["chunks"]) == 2
        here: list[Unit] = exp.units(DEFAULT_CONFIGS)
        local = combine_rates([run_unit(u)["metrics"] for u in here])
        for key in ("scheduling_rate", "symbols_rate", "service_failure_rate", "schedules"):
            assert res["metrics"][key] == pytest.approx(local[key], rel=1e-12), key


def test_conventional_e_mse_is_the_open_loop_theory(quick, paper_world):
    """Without sensing, UE 1's E[MSE] for t+1 after slot t is eq. (38) with P^(c) = 0 and
    Q^(o) = sum_{k<=t} A^k Q_w A^k^T (x_bar stays 0): every slot of our run, and the report's
    "at 60 s" row, equal it."""
    from scc.models.positioning import expected_mse, projected_variance
    res = quick["results"]["fig05_conventional"]
    w, p = paper_world, paper_world.plant
    mse = an.series(res, "exp_mse")[:, 0]
    q = np.zeros((6, 6))
    for t in range(len(mse)):
        q = p.a @ q @ p.a.T + p.q_w
        d = np.array([projected_variance(w.ue_h[0, i], q[:2, :2]) for i in range(3)])
        assert mse[t] == pytest.approx(expected_mse(w.ue_s[0], w.ue_base[0], d, d,
                                                    np.zeros(3)), rel=1e-9), t
    rows = {r.row.key: r for r in side_by_side(quick["results"])}
    assert rows[("Fig. 5c", "conventional: E[MSE] of UE 1 at 60 s")].row.ours == \
        f"{math.sqrt(mse[-1]):.3f}² m²"


def test_continuous_resources_and_success_match_the_fading_theory(quick, paper):
    """The continuous scheme senses every slot (1 /s, Fig. 13a-14a), spends 3 E[min(theta, cap)]
    symbols per slot (eq. 72 over |h|^2 ~ Exp(1), by quadrature) and succeeds with
    (E P^(s))^3 (eq. 37, 70: independent links); the periodic scheme senses 1/7 of slots."""
    from scipy.integrate import quad

    from scc.models.blocklength import blocklength, q_inverse, success_probability
    from scc.models.channel import mean_snr
    res = quick["results"]["fig08_long_continuous"]["metrics"]
    r = paper.radio
    snr = mean_snr(r.tx_power_dbm, r.noise_power_dbm, r.path_gain_db_at_1m, 1000.0,
                   r.path_loss_exponent)
    qi = q_inverse(1 - paper.scheme.success_rate ** (1 / 3))

    def theta(x):
        return min(blocklength(qi, snr * x, r.data_bits), r.max_blocklength_symbols)

    def expect(f):
        return sum(quad(lambda x: f(x) * math.exp(-x), a, b, limit=200)[0]
                   for a, b in ((0, 1 / snr), (1 / snr, np.inf)))
    sym = 3 * expect(theta)
    ps = expect(lambda x: success_probability(theta(x), snr * x, r.data_bits))
    n = res["schedules"]
    assert res["scheduling_rate"] == 1.0
    assert res["symbols_rate"] == pytest.approx(sym, rel=0.02)
    assert abs(res["sensing_success_rate"] - ps ** 3) < 4 * math.sqrt(ps ** 3 * (1 - ps ** 3) / n)
    per = quick["results"][mse_name("periodic", 12)]["metrics"]
    assert per["scheduling_rate"] == pytest.approx(1 / 7, abs=1 / per["slots"])


def test_variants_and_seed_spread_are_what_they_claim(quick):
    """A printed-B run's config has dynamics.discretisation = paper and differs from the
    default's; seed k of a spread run is the run with seed scenario seed + k (seed 0 is the
    headline run itself); the report's spread rows and the Fig. 7e note use those runs."""
    r = quick["results"]
    b = r["fig07_continuous__printedB"]
    assert b["config"]["dynamics"]["discretisation"] == "paper"
    assert r["fig07_continuous"]["config"]["dynamics"]["discretisation"] == "exact"
    assert r["fig08_long_continuous__intTheta"]["config"]["radio"]["integer_blocklength"] is True
    assert an.series(b, "qc_diag").tolist() != an.series(r["fig07_continuous"], "qc_diag").tolist()
    spread = r["fig07_continuous__seeds"]
    assert spread["seeds"][0] == r["fig07_continuous"]["seeds"][0]
    assert spread["seed_series"][0]["exp_mse"] == r["fig07_continuous"]["series"]["exp_mse"]
    assert spread["seed_series"][1]["exp_mse"] != spread["seed_series"][0]["exp_mse"]
    med = np.median([math.sqrt(np.max(np.asarray(s["exp_mse"])[:, 0]))
                     for s in spread["seed_series"]])
    rows = {x.row.key: x for x in side_by_side(r)}
    assert rows[("Fig. 7e", "continuous: max E[MSE] of UE 1 in 60 s")].spread.startswith(
        f"{med:.3g}² m²")
    assert f"the median is {med:.2f}² m²" in (quick["out"] / "report.md").read_text()


def test_optimized_column_is_the_optimized_schemes_own_run(quick):
    """The report's optimized column comes from runs of the optimized scheme on the proposed
    scheme's seeds (how much less it spends and fails is tested over 2 x 10^5 slots in
    tests/test_optimized.py, where a 10^4-slot run's noise cannot hide a threefold failure)."""
    r = quick["results"]
    opt, prop = r["fig08_long_optimized"], r["fig08_long_proposed"]
    assert opt["scheme"] == opt["config"]["scheme"]["name"] == "optimized"
    assert prop["scheme"] == prop["config"]["scheme"]["name"] == "proposed"
    assert opt["seeds"] == prop["seeds"]
    assert opt["metrics"]["symbols_rate"] < 0.85 * prop["metrics"]["symbols_rate"]


def test_shared_sweep_points_are_their_own_runs(quick):
    """A continuous or periodic sweep point taken from its sweep's shared run (one run counted
    at every MSE_req, scc.reproduce.sharing) has exactly the metrics its own run gives, rerun
    here, and its result names the run it shares; so does the Fig. 12b point that is the same
    computation as a Fig. 12a one (the paper's lambda and P_req); a proposed point at another
    MSE_req runs alone."""
    r = quick["results"]
    by_name = {e.name: e for e in quick["plan"]}
    assert mse_name("proposed", 10) in r[lp_name(0.8, 0.95)]["shared_run"]["experiments"]
    for name in (mse_name("periodic", 3), mse_name("continuous", 12),
                 mse_name("periodic", 12) + "__printedB", lp_name(0.8, 0.95)):
        shared = r[name]["shared_run"]
        assert name in shared["experiments"] and len(shared["experiments"]) > 1
        own = [run_unit(u)["metrics"] for u in by_name[name].units(DEFAULT_CONFIGS)]
        assert r[name]["metrics"] == combine_rates(own), name
    assert "shared_run" not in r[mse_name("proposed", 3)]


def test_default_budget_is_the_papers():
    """Sec. V-D: 10^6 slots per sweep point by default, 10^4 with --quick."""
    assert Budget.for_mode(False).sweep_slots == 10**6
    assert Budget.for_mode(True).sweep_slots == 10**4
    exps = plan(Budget.for_mode(False), scenario_seeds(DEFAULT_CONFIGS))
    sweeps = [e for e in exps if e.name.startswith("fig12") and "__" not in e.name
              and e.scheme != "optimized"]
    assert len(sweeps) == 11 * 3 + 36
    assert all(e.slots == 10**6 for e in sweeps)


def _limit_table(report: str) -> dict[str, list[str]]:
    section = report.split("## Distance to the causal limit")[1].split("\n## ")[0]
    rows = [ln.strip("|").split("|") for ln in section.splitlines() if ln.startswith("| fig")]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


def test_report_puts_each_scheme_above_the_causal_limit(quick):
    """The report's distance to the causal limit (docs/schemes.md): every scheme's measured
    symbols above the causal limit (within the Monte Carlo noise of a 10^4-slot point where the
    window is empty and sensing every slot is the limit), the limit at or above the oracle's,
    the distance column the ratio of the two, the measured column the run's own metric, and a
    tighter MSE_req a higher limit."""
    rows = _limit_table((quick["out"] / "report.md").read_text())
    assert {"fig08_long_proposed", "fig08_long_optimized"} <= set(rows)
    for name, (mse, p_req, sym, causal, above, oracle) in rows.items():
        sym, causal, oracle = float(sym), float(causal), float(oracle)
        assert oracle <= causal < sym / 0.98, name
        if name.startswith("fig08_long"):
            assert oracle < causal < sym, name
        assert float(above.rstrip(" %")) == pytest.approx(100 * (sym / causal - 1), abs=0.1)
        assert sym == pytest.approx(_metric(quick["results"], name, "symbols_rate"), abs=0.006)
    assert float(rows[mse_name("proposed", 2)][3]) > float(rows[mse_name("proposed", 12)][3])



def test_committed_report_says_sil_and_batch_agree_and_names_no_machine():
    """docs/reproduction/report.md (committed from a full-budget run): both Fig. 11 checks say
    the SIL and the batch engine agree, it was run at the default budget, and no path of the
    machine that ran it appears."""
    text = (ROOT / "docs" / "reproduction" / "report.md").read_text()
    sil = text.split("## SIL and batch engine (Fig. 11)")[1].split("\n## ")[0]
    lines = [ln for ln in sil.splitlines() if ln.startswith("- ")]
    assert len(lines) == 2 and all("the SIL and the batch engine agree" in ln for ln in lines)
    assert "Mode: default" in text
    assert "/tmp/" not in text and "/work/" not in text and "/home/" not in text

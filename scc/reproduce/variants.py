"""The headline rows under each model variant side by side, their spread over seeds, and the
paper's internal inconsistencies, all computed from the results.

A *view* is a {base experiment name: result} mapping the headline row functions read: the
default model, eq. (59)/(65) as printed ("printed B"), whole-symbol theta, and the beyond-paper
scheme (its results under the proposed scheme's names). Rows are matched across views by
(figure, quantity).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import analysis as an
from .experiments import INTEGER_THETA, OPTIMIZED_FOR, PRINTED_B, SEEDS, mse_name
from .headline import UAV, UE, Row, headline_rows


def base_view(results: dict[str, dict]) -> dict[str, dict]:
    """The default model's results (no variant suffix)."""
    return {k: v for k, v in results.items() if "__" not in k and "optimized" not in k}


def variant_view(results: dict[str, dict], suffix: str) -> dict[str, dict]:
    """The results of one variant under their base names; Fig. 11 rows read the SIL runs, which
    a variant has as batch runs only."""
    view = {k[:-len(suffix)]: v for k, v in results.items() if k.endswith(suffix)}
    for scheme in ("periodic", "proposed"):
        if f"fig11_{scheme}_batch" in view:
            view[f"fig11_{scheme}_sil"] = view[f"fig11_{scheme}_batch"]
    return view


def optimized_view(results: dict[str, dict]) -> dict[str, dict]:
    """The default view with the proposed scheme's runs replaced by the optimized scheme's
    (the λ × P_req grid, a proposed-only sweep, left out)."""
    view = {k: v for k, v in base_view(results).items() if not k.startswith("fig12b")}
    for prop, opt in OPTIMIZED_FOR.items():
        view.pop(prop, None)
        if opt in results:
            view[prop] = results[opt]
    return view


def seed_views(results: dict[str, dict], suffix: str = "") -> list[dict[str, dict]]:
    """One view per seed of the spread runs (SEEDS), over the default or a variant view."""
    base = base_view(results) if not suffix else variant_view(results, suffix)
    spread = {k[:-len(suffix + SEEDS)]: v for k, v in results.items()
              if k.endswith(suffix + SEEDS) and (suffix or PRINTED_B not in k)}
    if not spread:
        return []
    n = min(len(v["seed_series"]) for v in spread.values())
    views = []
    for k in range(n):
        view = dict(base)
        for name, res in spread.items():
            view[name] = {**res, "series": res["seed_series"][k], "metrics": res["chunks"][k]}
        if "fig11_proposed_batch" in spread:
            view["fig11_proposed_sil"] = view["fig11_proposed_batch"]
            view["fig11_periodic_sil"] = view["fig11_periodic_batch"]
        views.append(view)
    return views


@dataclass(frozen=True)
class Spread:
    median: float
    low: float
    high: float
    n: int
    unit: str

    def text(self) -> str:
        return f"{self.median:.3g}{self.unit}; {self.low:.3g}–{self.high:.3g} ({self.n} seeds)"


def spreads(views: list[dict[str, dict]]) -> dict[tuple[str, str], Spread]:
    """Median and range over seeds of every row that carries a value (one realisation)."""
    values: dict[tuple[str, str], list[float]] = {}
    units: dict[tuple[str, str], str] = {}
    for view in views:
        for row in headline_rows(view):
            if row.value is not None:
                values.setdefault(row.key, []).append(row.value)
                units[row.key] = row.unit
    return {k: Spread(float(np.median(v)), float(np.min(v)), float(np.max(v)), len(v),
                      units[k]) for k, v in values.items()}


# Figures whose rows compare the proposed scheme with another (its quantity may not say so).
PROPOSED_FIGURES = ("Fig. 8", "Fig. 10", "Fig. 11", "Fig. 12", "Fig. 13", "Fig. 14")


@dataclass(frozen=True)
class SideBySide:
    row: Row                    # default model
    printed_b: str
    integer_theta: str
    optimized: str
    spread: str                 # default model's spread over seeds ("" when not one realisation)
    spread_printed_b: str


def side_by_side(results: dict[str, dict]) -> list[SideBySide]:
    """Every headline row of the default model with the same row under the other views."""
    def by_key(view):
        return {r.key: r for r in headline_rows(view)}
    default = headline_rows(base_view(results))
    pb, it = by_key(variant_view(results, PRINTED_B)), by_key(variant_view(results, INTEGER_THETA))
    opt = by_key(optimized_view(results))
    sp, sp_b = spreads(seed_views(results)), spreads(seed_views(results, PRINTED_B))
    out = []
    for r in default:
        def cell(rows, other_schemes_only=False):
            o = rows.get(r.key)
            if o is None or o.ours == "not run" or r.quantity.startswith("SIL vs batch"):
                return "–"
            return "=" if other_schemes_only and o.ours == r.ours else o.ours
        mine = "proposed" in r.quantity or r.figure.startswith(PROPOSED_FIGURES)
        out.append(SideBySide(r, cell(pb), cell(it), cell(opt, other_schemes_only=not mine),
                              sp[r.key].text() if r.key in sp else "",
                              sp_b[r.key].text() if r.key in sp_b else ""))
    return out


# ------------------------------------------------------------------ inconsistencies, choices

def _max_consecutive_misses(res: dict, uav: int) -> int:
    """Longest run of consecutive scheduled-and-failed sensings of `uav` (a success between
    two failures breaks a run; unscheduled slots do not)."""
    j = uav - 1
    phi = an.series(res, "phi")[:, j].astype(bool)
    succ = an.series(res, "success")[:, j].astype(bool)
    best = run = 0
    for p, s in zip(phi, succ):
        if p:
            run = 0 if s else run + 1
            best = max(best, run)
    return best


def _seed_results(results: dict[str, dict], name: str) -> list[dict]:
    res = results.get(name + SEEDS)
    if res is None:
        return []
    return [{**res, "series": s, "metrics": m} for s, m in zip(res["seed_series"], res["chunks"])]


def inconsistencies(results: dict[str, dict]) -> list[str]:
    """The paper's own figures that contradict each other or rest on one draw, with our numbers."""
    notes = []
    cont = _seed_results(results, "fig07_continuous")
    if cont:
        mse = [math.sqrt(an.ue_stats(r, UE)["max_exp_mse"]) for r in cont]
        ours = math.sqrt(an.ue_stats(results["fig07_continuous"], UE)["max_exp_mse"]) \
            if "fig07_continuous" in results else float("nan")
        notes.append(
            f"Fig. 7e (continuous, max E[MSE] of UE 1 in 60 s, paper 1.847² m²): our scenario "
            f"seed gives {ours:.3f}² m², but that is one seed's spike: over {len(mse)} seeds the "
            f"median is {np.median(mse):.2f}² m² (range {min(mse):.2f}²–{max(mse):.2f}² m²). A "
            "maximum over 60 slots of one realisation is not a model quantity.")
    per = _seed_results(results, "fig09_periodic")
    if per and "fig09_periodic" in results:
        ours = results["fig09_periodic"]
        runs = [_max_consecutive_misses(r, UAV) for r in per]
        env = [an.uav_stats(r, UAV)["max_envelope"] for r in per]
        single = [e for e, k in zip(env, runs) if k == 1]
        double = [e for e, k in zip(env, runs) if k >= 2]
        part = (f"; over {len(per)} seeds, runs with at most single misses reach a median "
                f"±{np.median(single):.1f} m" if single else "")
        part += (f", runs with a double miss ±{np.median(double):.1f} m" if double else "")
        notes.append(
            "Fig. 9a (periodic, max ±3σ envelope of UAV_A 7, paper ±50.05 m): in our scenario "
            f"seed UAV_A 7 misses {_max_consecutive_misses(ours, UAV)} periodic sensing(s) in a "
            f"row (max envelope ±{an.uav_stats(ours, UAV)['max_envelope']:.1f} m), while the "
            "paper's Fig. 9c misses are single (29 s, 43 s, 57 s, never two in a row): the "
            f"+{100 * (an.uav_stats(ours, UAV)['max_envelope'] / 50.05 - 1):.0f} % compares a "
            f"double missed sensing with the paper's single one{part}.")
    p2, c2, r2 = (results.get(mse_name(s, 2)) for s in ("proposed", "continuous", "periodic"))
    if p2 and c2 and r2:
        notes.append(
            "Fig. 12a at MSE_req = 2² m² (paper: 71.5 % fewer failures than periodic) "
            "contradicts the paper's own Fig. 13a/14a and 7e: at 2² the proposed scheme senses "
            "every slot like the continuous one (Fig. 13a/14a: ≈ 0 % reduction), and the "
            "continuous scheme's E[MSE] of UE 1 stays below 1.847² < 2² m² (Fig. 7e), so by "
            "the paper's own figures the proposed scheme should hardly fail at 2² and its "
            "reduction against the periodic scheme should be near 100 %, not 71.5 %. Ours: "
            f"proposed {p2['metrics']['service_failure_rate']:.3e}, continuous "
            f"{c2['metrics']['service_failure_rate']:.3e}, periodic "
            f"{r2['metrics']['service_failure_rate']:.3e}.")
    p12, c12 = results.get(mse_name("proposed", 12)), results.get(mse_name("continuous", 12))
    if p12 and c12:
        s12 = an.reduction(p12["metrics"]["scheduling_rate"], c12["metrics"]["scheduling_rate"])
        notes.append(
            "Fig. 13a at MSE_req = 12² m² (paper: 83.1 % fewer schedules than continuous) "
            "contradicts the paper's Fig. 8c at its default 10² m² (86.1 %): a looser "
            "requirement can only lower the proposed scheme's scheduling rate (the paper's "
            "Fig. 13a curve falls with MSE_req), so the reduction at 12² must be at least the "
            f"one at 10². Ours at 12²: {100 * s12:.1f} %.")
    return notes


def model_choices(results: dict[str, dict]) -> list[str]:
    """Which model choice (printed B, whole-symbol theta) moves which headline number."""
    rows = {r.row.key: r for r in side_by_side(results)}
    out = []

    def line(key, what):
        r = rows.get(key)
        if r is None:
            return
        out.append(f"{what}: paper {r.row.paper}; default model (exact ZOH, real θ) "
                   f"{r.row.ours}; printed B {r.printed_b}; whole-symbol θ {r.integer_theta}.")
    line(("Fig. 7a", "continuous: UAV_A 7 ±3σ envelope, typical / max"),
         "Continuous envelope of UAV_A 7 (Fig. 7a)")
    line(("Fig. 12b", "max failure rate over λ ≤ 0.8, P_req ≥ 0.80"),
         "Fig. 12b bound")
    line(("Fig. 13b", "scheduling rate at [λ, P_req] = [0.5, 0.70]"),
         "Fig. 13b at [0.5, 0.70]")
    line(("Fig. 13b", "scheduling rate at [λ, P_req] = [1.0, 0.95]"),
         "Fig. 13b at [1.0, 0.95]")
    line(("Fig. 8c", "overall symbols reduction vs continuous (long run)"),
         "Fig. 8c symbols reduction (long run)")
    return out


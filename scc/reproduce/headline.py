"""The paper's headline numbers (Sec. V) beside ours, as table rows.

Each row names the figure, the quantity, the paper's value, ours, the producer of ours and a
plain difference (percentage points for reductions, relative for values). No judgement is
hidden here: a value missing from the results is reported as "not run".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import analysis as an
from .experiments import SWEEP_LAMBDA, SWEEP_P_REQ, lp_name, mse_name

UE = 1           # the UE the paper's Fig. 5c-7f, 10, 11 show
UAV = 7          # the UAV_A the paper's Fig. 5b-7d, 9 show
UE1_UAVS = (4, 6, 7)


@dataclass(frozen=True)
class Row:
    figure: str
    quantity: str
    paper: str
    ours: str
    diff: str
    source: str
    note: str = ""
    value: float | None = None     # set on rows that rest on one random realisation: the
    unit: str = ""                 # number shown (its spread over seeds is in the report)

    @property
    def key(self) -> tuple[str, str]:
        return self.figure, self.quantity


def _pct(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def _pp(ours: float | None, paper: float) -> str:
    if ours is None or not math.isfinite(ours):
        return ""
    return f"{100 * (ours - paper):+.1f} pp"


def _rel(ours: float | None, paper: float) -> str:
    if ours is None or not math.isfinite(ours) or paper == 0:
        return ""
    return f"{100 * (ours / paper - 1):+.0f} %"


def _sq(mse: float) -> str:
    """An MSE in the paper's form r² m²."""
    return f"{math.sqrt(mse):.3f}² m²"


def _src(res: dict | list[dict]) -> str:
    items = res if isinstance(res, list) else [res]
    producers = sorted({r["producer"] for r in items})
    slots = sorted({r["slots"] for r in items})
    return f"{' + '.join(producers)}, {'/'.join(f'{s:,}' for s in slots)} slots"


def _missing(figure: str, quantity: str, paper: str) -> Row:
    return Row(figure, quantity, paper, "not run", "", "")


def conventional_rows(r: dict[str, dict]) -> list[Row]:
    """Sec. V-A, Fig. 5: the system without sensing and control (UE 1)."""
    res = r.get("fig05_conventional")
    if res is None:
        return [_missing("Fig. 5c", "conventional: E[MSE] / ILS error of UE 1 at 60 s",
                         "156.7² m² / 164.2 m")]
    req = res["config"]["positioning"]["mse_req_m2"]
    mse = an.series(res, "exp_mse")[:, UE - 1]
    err = an.series(res, "ils_err")[:, UE - 1]
    t_mse = an.first_exceed_s(mse, req)
    t_err = an.first_exceed_s(err, math.sqrt(req))
    s = an.ue_stats(res, UE)
    dev = np.abs(an.deviation(res, UAV))
    dev_all = np.abs(an.series(res, "dev")).max()
    return [
        Row("Fig. 5c", "conventional: first time E[MSE] of UE 1 > MSE_req", "10 s",
            "never" if t_mse is None else f"{t_mse:.0f} s",
            "" if t_mse is None else f"{t_mse - 10:+.0f} s", _src(res)),
        Row("Fig. 5c", "conventional: first time ILS error of UE 1 > √MSE_req", "≈ 15 s",
            "never" if t_err is None else f"{t_err:.0f} s",
            "" if t_err is None else f"{t_err - 15:+.0f} s", _src(res),
            value=math.inf if t_err is None else t_err, unit=" s"),
        Row("Fig. 5c", "conventional: E[MSE] of UE 1 at 60 s", "156.7² m²",
            _sq(s["final_exp_mse"]), _rel(math.sqrt(s["final_exp_mse"]), 156.7) + " (RMSE)",
            _src(res)),
        Row("Fig. 5c", "conventional: ILS error of UE 1 at 60 s", "164.2 m",
            f"{s['final_err']:.1f} m", _rel(s["final_err"], 164.2), _src(res),
            value=s["final_err"], unit=" m"),
        Row("Fig. 5b", "conventional: max |deviation| after 40 s, UAV_A 7 / any UAV_A",
            "hundreds of m", f"{dev[40:].max():.1f} m / {dev_all:.1f} m", "", _src(res),
            "the ±3σ envelope of UAV_A 7 reaches "
            f"±{an.uav_stats(res, UAV)['max_envelope']:.0f} m"),
    ]


def proposed_continuous_rows(r: dict[str, dict]) -> list[Row]:
    """Sec. V-A/B, Fig. 6-7: maxima of UE 1 and UAV_A 7 envelopes in 60 s."""
    rows = []
    prop, cont = r.get("fig06_proposed"), r.get("fig07_continuous")
    if prop is not None:
        s = an.ue_stats(prop, UE)
        u = an.uav_stats(prop, UAV)
        rows += [
            Row("Fig. 6c, 7f", "proposed: max E[MSE] of UE 1 in 60 s", "7.717² m²",
                _sq(s["max_exp_mse"]), _rel(math.sqrt(s["max_exp_mse"]), 7.717) + " (RMSE)",
                _src(prop), value=math.sqrt(s["max_exp_mse"]), unit="² m²"),
            Row("Fig. 6c / 7f", "proposed: max ILS error of UE 1 in 60 s",
                "12.44 m (V-A) / 8.537 m (V-B)", f"{s['max_err']:.2f} m", "", _src(prop),
                "the paper's V-A and V-B are two realisations; ours is one (the same run)",
                value=s["max_err"], unit=" m"),
            Row("Fig. 6b, 7b", "proposed: UAV_A 7 ±3σ envelope max / max |deviation|",
                "±20.00 m (V-A), ±19.33 m (V-B)",
                f"±{u['max_envelope']:.2f} m / {u['max_abs_dev']:.2f} m",
                _rel(u["max_envelope"], 19.33), _src(prop), value=u["max_envelope"], unit=" m"),
        ]
    if cont is not None:
        s = an.ue_stats(cont, UE)
        env = an.envelope_3sigma(cont, UAV)
        rows += [
            Row("Fig. 7e", "continuous: max E[MSE] of UE 1 in 60 s", "1.847² m²",
                _sq(s["max_exp_mse"]), _rel(math.sqrt(s["max_exp_mse"]), 1.847) + " (RMSE)",
                _src(cont), value=math.sqrt(s["max_exp_mse"]), unit="² m²"),
            Row("Fig. 7e", "continuous: max ILS error of UE 1 in 60 s", "3.023 m",
                f"{s['max_err']:.3f} m", _rel(s["max_err"], 3.023), _src(cont),
                value=s["max_err"], unit=" m"),
            Row("Fig. 7a", "continuous: UAV_A 7 ±3σ envelope, typical / max",
                "±2.973 m / ±4.607 m",
                f"±{np.median(env[5:]):.3f} m / ±{env.max():.3f} m",
                _rel(float(np.median(env[5:])), 2.973), _src(cont),
                value=float(np.median(env[5:])), unit=" m (typical)"),
        ]
    return rows


def resource_rows(r: dict[str, dict]) -> list[Row]:
    """Fig. 8: scheduling and symbols reductions, per UAV_A and overall (60 s and long run)."""
    rows = []
    for label, prop_n, cont_n in (("60 s", "fig06_proposed", "fig07_continuous"),
                                  ("long run", "fig08_long_proposed", "fig08_long_continuous")):
        prop, cont = r.get(prop_n), r.get(cont_n)
        if prop is None or cont is None:
            rows.append(_missing("Fig. 8", f"reductions vs continuous ({label})", ""))
            continue
        ps, py = an.per_uav_rates(prop)
        cs, cy = an.per_uav_rates(cont)
        red_s, red_y = 1 - ps / cs, 1 - py / cy
        o_s = an.reduction(prop["metrics"]["scheduling_rate"], cont["metrics"]["scheduling_rate"])
        o_y = an.reduction(prop["metrics"]["symbols_rate"], cont["metrics"]["symbols_rate"])
        src = _src([prop, cont])
        rows += [
            Row("Fig. 8a", f"per-UAV_A scheduling reduction vs continuous ({label})",
                "83.3–86.7 %", f"{_pct(red_s.min())}–{_pct(red_s.max())}", "", src),
            Row("Fig. 8b", f"per-UAV_A symbols reduction vs continuous ({label})",
                "67.5–90.9 %", f"{_pct(red_y.min())}–{_pct(red_y.max())}", "", src),
            Row("Fig. 8c", f"overall scheduling reduction vs continuous ({label})", "86.1 %",
                _pct(o_s), _pp(o_s, 0.861), src, **_one(label == "60 s", o_s)),
            Row("Fig. 8c", f"overall symbols reduction vs continuous ({label})", "82.7 %",
                _pct(o_y), _pp(o_y, 0.827), src, **_one(label == "60 s", o_y)),
        ]
    return rows


def _one(single: bool, fraction: float | None) -> dict:
    """Row value of a reduction that rests on one realisation (as a percentage)."""
    if not single or fraction is None:
        return {}
    return {"value": 100 * fraction, "unit": " %"}


def _failed_sensing_times(res: dict, uav: int) -> list[int]:
    j = uav - 1
    phi = an.series(res, "phi")[:, j].astype(bool)
    succ = an.series(res, "success")[:, j].astype(bool)
    return [int(t + 1) for t in np.flatnonzero(phi & ~succ)]


def low_success_rows(r: dict[str, dict]) -> list[Row]:
    """Sec. V-C, Fig. 9-10: P_req = 0.70, periodic vs proposed, 120 s."""
    per, prop = r.get("fig09_periodic"), r.get("fig09_proposed")
    if per is None or prop is None:
        return [_missing("Fig. 9-10", "low success rate", "")]
    req = per["config"]["positioning"]["mse_req_m2"]
    src = _src([per, prop])
    n_fail = {name: int((an.series(res, "exp_mse")[:, UE - 1] > req).sum())
              for name, res in (("periodic", per), ("proposed", prop))}
    pf = _failed_sensing_times(per, UAV)
    qf = _failed_sensing_times(prop, UAV)
    phi = an.series(prop, "phi")[:, UAV - 1].astype(bool)
    followed = [t for t in qf if t < len(phi) and phi[t]]      # slot t (0-based) ends at t+1 s
    return [
        Row("Fig. 9a", "periodic: max ±3σ envelope of UAV_A 7", "±50.05 m",
            f"±{an.uav_stats(per, UAV)['max_envelope']:.2f} m",
            _rel(an.uav_stats(per, UAV)["max_envelope"], 50.05), src,
            value=an.uav_stats(per, UAV)["max_envelope"], unit=" m"),
        Row("Fig. 9b", "proposed: max ±3σ envelope of UAV_A 7", "±19.33 m",
            f"±{an.uav_stats(prop, UAV)['max_envelope']:.2f} m",
            _rel(an.uav_stats(prop, UAV)["max_envelope"], 19.33), src,
            value=an.uav_stats(prop, UAV)["max_envelope"], unit=" m"),
        Row("Fig. 9c", "periodic: failed sensings of UAV_A 7", "29 s, 43 s, 57 s",
            ", ".join(f"{t} s" for t in pf) or "none", "", src,
            "the fading draws are not the paper's"),
        Row("Fig. 9d", "proposed: failed sensings of UAV_A 7 (re-sensed next slot)",
            "57 s, 72 s (both)", ", ".join(f"{t} s" for t in qf) or "none",
            f"{len(followed)} of {len(qf)} re-sensed next slot", src),
        Row("Fig. 10a/b", "UE 1 slots with E[MSE] > MSE_req, periodic / proposed",
            "several / 0", f"{n_fail['periodic']} / {n_fail['proposed']}", "", src),
    ]


def blocking_rows(r: dict[str, dict]) -> list[Row]:
    """Sec. V-C, Fig. 11: intermittent link blocking, through the SIL (and the batch check)."""
    per, prop = r.get("fig11_periodic_sil"), r.get("fig11_proposed_sil")
    if per is None or prop is None:
        return [_missing("Fig. 11", "link blocking (SIL)", "")]
    src = _src([per, prop])
    red = an.per_ue_reductions(prop["metrics"]["service_failure_rate_per_ue"],
                               per["metrics"]["service_failure_rate_per_ue"])
    defined = [v for v in red if v is not None]
    mse_p = an.ue_stats(per, UE)["max_exp_mse"]
    mse_q = an.ue_stats(prop, UE)["max_exp_mse"]
    rows = [
        Row("Fig. 11a/b", "max E[MSE] of UE 1, periodic / proposed", "18.47² / 12.01² m²",
            f"{_sq(mse_p)} / {_sq(mse_q)}",
            f"{_rel(math.sqrt(mse_p), 18.47)} / {_rel(math.sqrt(mse_q), 12.01)} (RMSE)", src,
            value=math.sqrt(mse_q), unit="² m² (proposed)"),
        Row("Fig. 11e", "per-UE failure-rate reduction vs periodic (15 UEs)", "76.2–96.3 %",
            f"{_pct(min(defined))}–{_pct(max(defined))}" if defined else "n/a", "", src,
            f"{len(red) - len(defined)} UE(s) without periodic failures" if
            len(defined) < len(red) else ""),
        Row("Fig. 11e", "mean per-UE failure rate, periodic / proposed", "",
            f"{per['metrics']['service_failure_rate']:.4f} / "
            f"{prop['metrics']['service_failure_rate']:.4f}", "", src),
    ]
    for scheme in ("periodic", "proposed"):
        batch = r.get(f"fig11_{scheme}_batch")
        sil = r.get(f"fig11_{scheme}_sil")
        if batch is not None and sil is not None:
            ag = an.sil_agreement(batch, sil)
            rows.append(Row("Fig. 11", f"SIL vs batch engine ({scheme})", "",
                            "agree" if ag.agrees else "DIFFER",
                            f"max |ΔE[MSE]| {ag.max_abs_exp_mse_diff:.1e} m²", src,
                            "same schedule, outcomes and per-UE failure rates"
                            if ag.agrees else ""))
    return rows


def mse_sweep_rows(r: dict[str, dict]) -> list[Row]:
    """Fig. 12a, 13a, 14a at MSE_req = 2² and 12² m²."""
    rows = []
    for rr, paper_fail in ((2, 0.715), (12, 0.997)):
        prop, per = r.get(mse_name("proposed", rr)), r.get(mse_name("periodic", rr))
        if prop is None or per is None:
            rows.append(_missing("Fig. 12a", f"failure reduction vs periodic at {rr}²", ""))
            continue
        red = an.reduction(prop["metrics"]["service_failure_rate"],
                           per["metrics"]["service_failure_rate"])
        rows.append(Row("Fig. 12a", f"failure-rate reduction vs periodic at MSE_req = {rr}² m²",
                        _pct(paper_fail), _pct(red), _pp(red, paper_fail), _src([prop, per]),
                        f"failure rate proposed {prop['metrics']['service_failure_rate']:.3e}, "
                        f"periodic {per['metrics']['service_failure_rate']:.3e}"))
    for rr, paper_s, paper_y in ((2, 0.0, 0.0), (12, 0.831, 0.826)):
        prop, cont = r.get(mse_name("proposed", rr)), r.get(mse_name("continuous", rr))
        if prop is None or cont is None:
            rows.append(_missing("Fig. 13a/14a", f"resource reduction at {rr}²", ""))
            continue
        s = an.reduction(prop["metrics"]["scheduling_rate"], cont["metrics"]["scheduling_rate"])
        y = an.reduction(prop["metrics"]["symbols_rate"], cont["metrics"]["symbols_rate"])
        src = _src([prop, cont])
        rows += [Row("Fig. 13a", f"scheduling reduction vs continuous at MSE_req = {rr}² m²",
                     _pct(paper_s) if rr == 12 else "≈ 0 % (same)", _pct(s), _pp(s, paper_s), src),
                 Row("Fig. 14a", f"symbols reduction vs continuous at MSE_req = {rr}² m²",
                     _pct(paper_y) if rr == 12 else "≈ 0 % (same)", _pct(y), _pp(y, paper_y), src)]
    return rows


def lambda_p_rows(r: dict[str, dict]) -> list[Row]:
    """Fig. 12b, 13b: failure rate in the λ ≤ 0.8, P ≥ 0.80 corner; scheduling at the corners."""
    rows = []
    corner = [r.get(lp_name(lam, p)) for lam in SWEEP_LAMBDA if lam <= 0.8 + 1e-9
              for p in SWEEP_P_REQ if p >= 0.80 - 1e-9]
    if all(c is not None for c in corner):
        worst = max(corner, key=lambda c: c["metrics"]["service_failure_rate"])
        f = worst["metrics"]["service_failure_rate"]
        holds = [lam for lam in SWEEP_LAMBDA if all(
            r[lp_name(x, p)]["metrics"]["service_failure_rate"] < 1.435e-4
            for x in SWEEP_LAMBDA if x <= lam + 1e-9 for p in SWEEP_P_REQ if p >= 0.80 - 1e-9
            if lp_name(x, p) in r)]
        rows.append(Row("Fig. 12b", "max failure rate over λ ≤ 0.8, P_req ≥ 0.80",
                        "< 1.435e-4", f"{f:.3e} (at λ={worst['params']['lambda']}, "
                        f"P={worst['params']['p_req']})",
                        "holds" if f < 1.435e-4 else "does not hold", _src(corner),
                        f"< 1.435e-4 for P_req ≥ 0.80 holds up to λ = {max(holds)}" if holds
                        else "no λ row meets it"))
    else:
        rows.append(_missing("Fig. 12b", "max failure rate over λ ≤ 0.8, P_req ≥ 0.80",
                             "< 1.435e-4"))
    hi, lo = r.get(lp_name(1.0, 0.95)), r.get(lp_name(0.5, 0.70))
    if hi is not None and lo is not None:
        a, b = hi["metrics"]["scheduling_rate"], lo["metrics"]["scheduling_rate"]
        src = _src([hi, lo])
        rows += [Row("Fig. 13b", "scheduling rate at [λ, P_req] = [1.0, 0.95]", "0.1307 /s",
                     f"{a:.4f} /s", _rel(a, 0.1307), src),
                 Row("Fig. 13b", "scheduling rate at [λ, P_req] = [0.5, 0.70]", "0.2633 /s",
                     f"{b:.4f} /s", _rel(b, 0.2633), src),
                 Row("Fig. 13b", "ratio of the two", "49.6 %", _pct(a / b), _pp(a / b, 0.496),
                     src)]
    return rows


def headline_rows(results: dict[str, dict]) -> list[Row]:
    """Every headline row, in the order of Sec. V."""
    return (conventional_rows(results) + proposed_continuous_rows(results)
            + resource_rows(results) + low_success_rows(results) + blocking_rows(results)
            + mse_sweep_rows(results) + lambda_p_rows(results))


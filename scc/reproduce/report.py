"""``report.md``: the paper's headline numbers beside ours, what produced each figure, seeds,
configs, and the sweep tables behind Fig. 12-14."""
from __future__ import annotations

from pathlib import Path

from . import analysis as an
from .experiments import (SIL, SWEEP_LAMBDA, SWEEP_P_REQ, SWEEP_RMSE_M, SWEEP_SCHEMES,
                          Experiment, lp_name, mse_name)
from .headline import Row, headline_rows
from .store import atomic_write_text

# Which experiments each figure is drawn from (the producer is read from their results).
FIGURE_SOURCES = {
    "fig05": ("fig05_conventional",),
    "fig06": ("fig06_proposed",),
    "fig07": ("fig07_continuous", "fig06_proposed"),
    "fig08": ("fig06_proposed", "fig07_continuous", "fig08_long_proposed",
              "fig08_long_continuous"),
    "fig09": ("fig09_periodic", "fig09_proposed"),
    "fig10": ("fig09_periodic", "fig09_proposed"),
    "fig11": ("fig11_periodic_sil", "fig11_proposed_sil"),
}


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def headline_section(rows: list[Row]) -> str:
    body = table(["figure", "quantity", "paper", "ours", "difference", "ours from", "note"],
                 [[r.figure, r.quantity, r.paper, r.ours, r.diff, r.source, r.note]
                  for r in rows])
    return "## Headline numbers: paper vs ours\n\n" + body + "\n"


def _producers(results: dict[str, dict], names: tuple[str, ...]) -> str:
    got = [results[n] for n in names if n in results]
    if not got:
        return "not run"
    return " + ".join(sorted({g["producer"] for g in got}))


def figures_section(results: dict[str, dict], figures: dict[str, Path | None],
                    root: Path) -> str:
    rows = []
    for name, path in figures.items():
        if name in FIGURE_SOURCES:
            src = FIGURE_SOURCES[name]
        else:
            src = tuple(n for n in results if n.startswith(("fig12a", "fig12b")))
        prod = _producers(results, src)
        if name == "fig11" and prod == SIL:
            prod = (f"{SIL} (bars and traces); the batch engine's per-UE rates are drawn as "
                    "ticks on (e)")
        shown = f"[{path.name}]({path.relative_to(root)})" if path else "not drawn (missing)"
        rows.append([name.replace("fig", "Fig. "), shown, prod, ", ".join(src[:4])
                     + (" ..." if len(src) > 4 else "")])
    return ("## Figures and what produced them\n\n"
            + table(["figure", "file", "produced by", "from experiments"], rows) + "\n")


def sil_section(results: dict[str, dict]) -> str:
    lines = ["## SIL and batch engine (Fig. 11)\n"]
    for scheme in ("periodic", "proposed"):
        b, s = results.get(f"fig11_{scheme}_batch"), results.get(f"fig11_{scheme}_sil")
        if b is None or s is None:
            lines.append(f"- {scheme}: not run")
            continue
        ag = an.sil_agreement(b, s)
        lines.append(f"- {scheme}: {'the SIL and the batch engine agree' if ag.agrees else 'DIFFER'}"
                     f": same schedule {ag.same_schedule}, same sensing outcomes "
                     f"{ag.same_outcomes}, max |ΔE[MSE]| {ag.max_abs_exp_mse_diff:.2e} m², "
                     f"max |Δ failure rate| over UEs {ag.max_abs_failure_rate_diff:.2e}. SIL "
                     f"output (traces, logs, .tlog): `{s.get('sil_out', '')}`.")
    return "\n".join(lines) + "\n"


def mse_sweep_section(results: dict[str, dict]) -> str:
    rows = []
    for r in SWEEP_RMSE_M:
        row = [f"{r}²"]
        for key, fmt in (("service_failure_rate", "{:.3e}"), ("scheduling_rate", "{:.4f}"),
                         ("symbols_rate", "{:.1f}")):
            for scheme in SWEEP_SCHEMES:
                res = results.get(mse_name(scheme, r))
                row.append("–" if res is None else fmt.format(res["metrics"][key]))
        rows.append(row)
    header = ["MSE_req (m²)"] + [f"{k} {s}" for k in ("failure", "sched/s", "symbols/s")
                                 for s in SWEEP_SCHEMES]
    return "## Fig. 12a-14a: MSE_req sweep\n\n" + table(header, rows) + "\n"


def lambda_p_section(results: dict[str, dict]) -> str:
    out = ["## Fig. 12b-14b: λ × P_req^(c) sweep (proposed)\n"]
    for key, title, fmt in (("service_failure_rate", "service failure rate", "{:.2e}"),
                            ("scheduling_rate", "schedules / UAV_A / s", "{:.4f}"),
                            ("symbols_rate", "symbols / UAV_A / s", "{:.1f}")):
        rows = []
        for lam in SWEEP_LAMBDA:
            row = [f"{lam:.1f}"]
            for p in SWEEP_P_REQ:
                res = results.get(lp_name(lam, p))
                row.append("–" if res is None else fmt.format(res["metrics"][key]))
            rows.append(row)
        out.append(f"{title}:\n\n" + table(["λ \\ P_req"] + [f"{p:.2f}" for p in SWEEP_P_REQ],
                                           rows) + "\n")
    return "\n".join(out)


def seeds_section(results: dict[str, dict], experiments: list[Experiment]) -> str:
    rows = []
    for exp in experiments:
        res = results.get(exp.name)
        status = "finished" if res else "missing"
        seeds = ", ".join(map(str, exp.seeds))
        chunks = f"{len(exp.seeds)} × {exp.chunk_slots:,}" if len(exp.seeds) > 1 else \
            f"{exp.slots:,}"
        rows.append([exp.name, exp.figure, exp.producer, exp.scheme, chunks, seeds,
                     f"[configs/{exp.name}.yaml](configs/{exp.name}.yaml)", status])
    return ("## Experiments, seeds and configs\n\n"
            "Each sweep point of 10^6 slots (10^4 with --quick) runs as independent chunks with "
            "consecutive seeds (scenario seed + k); each chunk starts at rest at the HPs, and the "
            "chunks' counts are summed (all metrics are rates). The same seeds are used at "
            "every sweep point (common random numbers). The resolved scenario of every "
            "experiment is in `configs/`.\n\n"
            + table(["experiment", "figure", "producer", "scheme", "slots", "seeds", "config",
                     "status"], rows) + "\n")


def notes_section(results: dict[str, dict]) -> str:
    """Where and why our numbers differ (stated, not tuned away)."""
    notes = [
        "Time-series figures are single random realisations (scenario seed); the paper's are "
        "others, so individual maxima (e.g. the max ILS error) are not expected to match.",
        "The ±3σ envelope uses the predicted second moment (eq. 29) of the mode actually "
        "taken in the previous slot (closed loop after a successful sensing, else open loop).",
        "UE 1 is served by UAV_A 4, 6 and 7 as in the paper (UE placement seed chosen for it); "
        "the UEs' positions otherwise differ from the paper's, which are not given.",
        "The panels (a) of Fig. 5 and 6 (maps of the system status) are not drawn.",
    ]
    r2 = results.get(mse_name("continuous", 2))
    if r2 is not None and r2["metrics"]["service_failure_rate"] > 0.01:
        notes.append(
            f"At MSE_req = 2² m² even continuous sensing fails "
            f"{r2['metrics']['service_failure_rate']:.1%} of UE-slots in our model (some UEs' "
            "error floor σ_r² tr P plus the closed-loop term exceeds 4 m²), so the proposed "
            "scheme, which then senses every slot, fails as often, and its reduction against "
            "the periodic scheme at 2² is bounded by that floor.")
    return "## Notes on differences\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def write_report(path: Path, results: dict[str, dict], experiments: list[Experiment],
                 figures: dict[str, Path | None], info: dict) -> Path:
    """Write report.md from the results present."""
    root = Path(path).parent
    mode = "--quick (10^4-slot sweeps)" if info.get("quick") else "default (10^6-slot sweeps)"
    where = f"Dask cluster {info['cluster']}" if info.get("cluster") else \
        f"embedded process pool ({info.get('workers') or 'one worker per core'})"
    head = (f"# Reproduction of Sec. V\n\nMode: {mode}; ran on the {where}; this invocation took "
            f"{info.get('wall_s', float('nan')):.1f} s ({len(info.get('finished', []))} "
            f"experiments run, {len(info.get('skipped', []))} resumed from earlier results"
            + (f", {len(info['failed'])} FAILED: {', '.join(info['failed'])}"
               if info.get("failed") else "") + ").\n\n"
            "Every number below is computed from `results/*.json`; the paper's values are quoted "
            "from its Sec. V. Differences are reported as they are.\n")
    parts = [head, headline_section(headline_rows(results)), figures_section(results, figures,
             root), sil_section(results), mse_sweep_section(results),
             lambda_p_section(results), seeds_section(results, experiments),
             notes_section(results)]
    atomic_write_text(Path(path), "\n".join(parts))
    return Path(path)

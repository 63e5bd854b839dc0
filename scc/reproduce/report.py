"""``report.md``: the paper's headline numbers beside ours, what produced each figure, seeds,
configs, and the sweep tables behind Fig. 12-14."""
from __future__ import annotations

from pathlib import Path

from . import analysis as an
from .experiments import (SWEEP_LAMBDA, SWEEP_P_REQ, SWEEP_RMSE_M, SWEEP_SCHEMES, Experiment,
                          lp_name, mse_name)
from .limit_table import limit_rows
from .units import SIL
from .variants import SideBySide, inconsistencies, model_choices, side_by_side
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


def headline_section(rows: list[SideBySide]) -> str:
    body = table(["figure", "quantity", "paper", "ours", "ours, printed B", "ours, whole-symbol θ",
                  "optimized scheme", "one realisation: median; range over seeds (ours / "
                  "printed B)", "difference (ours vs paper)", "ours from", "note"],
                 [[s.row.figure, s.row.quantity, s.row.paper, s.row.ours, s.printed_b,
                   s.integer_theta, s.optimized,
                   f"{s.spread} / {s.spread_printed_b}" if s.spread else "",
                   s.row.diff, s.row.source, s.row.note] for s in rows])
    return ("## Headline numbers: paper vs ours\n\n"
            "*ours*: the default model (exact ZOH discretisation, real-valued θ as eq. 72). "
            "*printed B*: `dynamics.discretisation: paper` (eq. 59/65 as printed, in the plant "
            "and the LQR). *whole-symbol θ*: `radio.integer_blocklength: true` (only the rows "
            "it can move are run). *optimized scheme*: the beyond-paper scheme "
            "(docs/schemes.md) in place of the proposed one on the same runs; = means the row "
            "does not involve the proposed scheme (the λ × P_req rows are not run for it). "
            "Rows that rest on one random realisation (the 60/120-slot time series) give the median and range of the same number over "
            "seeds (scenario seed + k); – is not run.\n\n" + body + "\n")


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
        rows.append([f"Fig. {int(name[3:])}", shown, prod, ", ".join(src[:4])
                     + (" ..." if len(src) > 4 else "")])
    return ("## Figures and what produced them\n\n"
            + table(["figure", "file", "produced by", "from experiments"], rows) + "\n")


def _shown_path(path: str, root: Path) -> str:
    """A run directory as the report shows it: relative to the report's own directory when it
    lies inside it, else its name only (the report names nothing of the machine it ran on)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(root.resolve()))
    except ValueError:
        return p.name


def sil_section(results: dict[str, dict], root: Path) -> str:
    lines = ["## SIL and batch engine (Fig. 11)\n"]
    for scheme in ("periodic", "proposed"):
        b, s = results.get(f"fig11_{scheme}_batch"), results.get(f"fig11_{scheme}_sil")
        if b is None or s is None:
            lines.append(f"- {scheme}: not run")
            continue
        ag = an.sil_agreement(b, s)
        verdict = "the SIL and the batch engine agree" if ag.agrees else "DIFFER"
        lines.append(f"- {scheme}: {verdict}"
                     f": same schedule {ag.same_schedule}, same sensing outcomes "
                     f"{ag.same_outcomes}, max |ΔE[MSE]| {ag.max_abs_exp_mse_diff:.2e} m², "
                     f"max |Δ failure rate| over UEs {ag.max_abs_failure_rate_diff:.2e}. SIL "
                     f"output (traces, logs, .tlog): `{_shown_path(s.get('sil_out', ''), root)}`.")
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


def limit_section(results: dict[str, dict]) -> str:
    rows = limit_rows(results)
    return ("## Distance to the causal limit\n\n"
            "The fewest symbols per UAV_A per second any causal scheme can spend on the same "
            "scenario while sensing at its success target and keeping the per-UAV condition (46) "
            "(the window after a sensing taken at zero predicted mean, so a lower bound), and the "
            "same for an oracle that knows every future slot's channels "
            "(docs/schemes.md, \"The causal limit\"; Monte Carlo over 10^5 slots of channel "
            "draws per UAV_A).\n\n"
            + (table(["experiment", "MSE_req", "P_req", "symbols / UAV_A / s", "causal limit",
                      "above the limit", "oracle limit"], rows) if rows else "(not run)")
            + "\n")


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
        if res and "shared_run" in res:
            status += f" (in the run of {res['shared_run']['run']})"
        seeds = ", ".join(map(str, exp.seeds))
        chunks = f"{len(exp.seeds)} × {exp.chunk_slots:,}" if len(exp.seeds) > 1 else \
            f"{exp.slots:,}"
        rows.append([exp.name, exp.figure, exp.producer, exp.scheme, chunks, seeds,
                     f"[configs/{exp.name}.yaml](configs/{exp.name}.yaml)", status])
    return ("## Experiments, seeds and configs\n\n"
            "Each sweep point of 10^6 slots (10^4 with --quick, N with --sweep-slots N) runs as independent chunks with "
            "consecutive seeds (scenario seed + k); each chunk starts at rest at the HPs, and the "
            "chunks' counts are summed (all metrics are rates). The same seeds are used at "
            "every sweep point (common random numbers). The continuous and periodic schemes "
            "never read MSE_req, so the points of their MSE_req sweeps that differ only in it "
            "are one run whose failures are counted at each point's MSE_req (the status names "
            "that run): exactly the numbers each point's own run gives. The resolved scenario of every "
            "experiment is in `configs/`.\n\n"
            + table(["experiment", "figure", "producer", "scheme", "slots", "seeds", "config",
                     "status"], rows) + "\n")


def notes_section(results: dict[str, dict]) -> str:
    """Where and why our numbers differ (stated, not tuned away)."""
    notes = [
        "Time-series figures are single random realisations (scenario seed); the paper's are "
        "others, so individual maxima (e.g. the max ILS error) are not expected to match; the "
        "headline table gives the median and range of each such number over seeds.",
        "The ±3σ envelope uses the predicted second moment (eq. 29) of the mode actually "
        "taken in the previous slot (closed loop after a successful sensing, else open loop). "
        "Being a second moment it includes the square of the predicted mean (MODEL_NOTES "
        "pitfall 5), so it does not shrink to the sensing noise right after a sensing.",
        "Every UAV_B→BS link has the same mean SNR in our channel model (each BS 1 km from "
        "its UAV_B), so the per-UAV_A symbol counts of Fig. 8b differ only through fading and "
        "scheduling; this is why our per-UAV_A symbols reductions span a narrower range than "
        "the paper's 67.5–90.9 %.",
        "UE 1 is served by UAV_A 4, 6 and 7 as in the paper (UE placement seed chosen for it); "
        "the UEs' positions otherwise differ from the paper's, which are not given.",
    ]
    row = [results[lp_name(0.8, p)]["metrics"]["service_failure_rate"]
           for p in SWEEP_P_REQ if p >= 0.80 - 1e-9 and lp_name(0.8, p) in results]
    if row and max(row) >= 1.435e-4:
        notes.append(
            f"Fig. 12b: at λ = 0.8 (the paper's default) and P_req ≥ 0.80 our failure rate is "
            f"{min(row):.1e}–{max(row):.1e}, above the paper's 1.435e-4 bound; the table says "
            "up to which λ the bound holds in our runs (and the printed-B column what eq. 59/65 "
            "as printed give).")
    return "## Notes on differences\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"


def consistency_section(results: dict[str, dict]) -> str:
    """The paper's internal inconsistencies and which model choice explains which number."""
    inc = inconsistencies(results)
    ch = model_choices(results)
    return ("## Where the paper contradicts itself\n\n"
            + ("\n".join(f"- {n}" for n in inc) if inc else "- (the runs it needs are missing)")
            + "\n\n## Which model choice explains what\n\n"
            "The paper's figures look simulated with eq. (59)/(65) as printed (B too large by "
            "Δt²/2, MODEL_NOTES pitfall 1): printed B narrows the continuous envelope to the "
            "paper's value and brings the Fig. 12b bound within reach, where the exact ZOH does "
            "not. Real-valued θ (eq. 72, our default) gives each link exactly its target "
            "success rate, whole symbols a little more; at P_req = 0.70 that margin matters "
            "and moves Fig. 13b.\n\n" + "\n".join(f"- {c}" for c in ch) + "\n")


def invocations_section(history: list[dict]) -> str:
    rows = []
    for k, h in enumerate(history, 1):
        mode = "--quick" if h.get("quick") else "default"
        where = f"Dask {h['cluster']}" if h.get("cluster") else \
            f"local pool ({h.get('workers') or 'one worker per core'})"
        flags = (" --resume" if h.get("resume") else "") + \
            (" (interrupted)" if h.get("interrupted") else "")
        rows.append([str(k), h.get("at", ""), mode + flags, where, f"{h.get('wall_s', 0):.1f} s",
                     str(h.get("finished", 0)), str(h.get("skipped", 0)),
                     ", ".join(h.get("failed", {})) or "none"])
    return ("## Invocations\n\nTime is the experiments' wall time of each call (figures and report "
            "take a few seconds more).\n\n"
            + table(["#", "at", "mode", "where", "time", "run", "resumed", "failed"], rows)
            + "\n")


def write_report(path: Path, results: dict[str, dict], experiments: list[Experiment],
                 figures: dict[str, Path | None], history: list[dict]) -> Path:
    """Write report.md from the results present and the invocation history (run.json)."""
    root = Path(path).parent
    last = history[-1] if history else {}
    budget = last.get("budget") or {}
    sweep = budget.get("sweep_slots", 10**4 if last.get("quick") else 10**6)
    mode = ("--quick" if last.get("quick") else "default" if sweep == 10**6 else
            f"reduced budget (--sweep-slots {sweep})")
    mode += (f" ({sweep:,}-slot sweep points and {budget.get('long_slots', sweep):,}-slot long "
             f"runs; {budget.get('spread_seeds', 20)} seeds for the spread of one-realisation "
             "rows)")
    missing = [e.name for e in experiments if e.name not in results]
    head = (f"# Reproduction of Sec. V\n\nMode: {mode}. {len(results)} of {len(experiments)} "
            "experiments have results" + (f"; missing: {', '.join(missing)}" if missing else "")
            + ".\n\nEvery number below is computed from `results/*.json`; the paper's values are "
            "quoted from its Sec. V. Differences are reported as they are.\n")
    parts = [head, headline_section(side_by_side(results)), consistency_section(results),
             figures_section(results, figures,
             root), sil_section(results, root), mse_sweep_section(results),
             limit_section(results), lambda_p_section(results),
             seeds_section(results, experiments),
             notes_section(results), invocations_section(history)]
    atomic_write_text(Path(path), "\n".join(parts))
    return Path(path)

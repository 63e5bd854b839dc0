"""The `scc` command: `scc sim` (batch engine), `scc sil` (the SIL system), `scc check`
(scenario tests), `scc plot` (a run's figure), `scc reproduce`."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from . import atomic, run_figure, schemes
from .config import ConfigError, Scenario, load_scenario, scenario_to_dict
from .models.geometry import GeometryError

EXIT_CONFIG = 2


def _progress(total: int, label: str):
    """A tqdm bar on a terminal; nothing when stderr is not a TTY."""
    if not sys.stderr.isatty() or total < 50_000:
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=total, desc=label, unit="slot", unit_scale=True, file=sys.stderr)

    def update(done: int, _total: int) -> None:
        bar.update(done - bar.n)
    return update, bar.close


def write_run(out: Path, sc: Scenario, metrics: dict, traces: dict | None) -> None:
    """metrics.json, config.yaml (fully resolved) and traces.npz under `out`."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(scenario_to_dict(sc), sort_keys=False))
    if traces is not None:
        np.savez_compressed(out / "traces.npz", **traces)
    atomic.write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")


def print_summary(m: dict) -> None:
    rate = m["sensing_success_rate"]
    print(f"{m['scenario']}: scheme {m['scheme']}, {m['slots']} slots, seed {m['seed']}")
    print(f"  scheduling      {m['scheduling_rate']:.4f} schedules / UAV_A / s")
    print(f"  symbols         {m['symbols_rate']:.2f} symbols / UAV_A / s")
    print(f"  sensing success {'-' if rate is None else f'{rate:.4f}'}")
    print(f"  service failure {m['service_failure_rate']:.3e} of UE-slots")
    print(f"  max E[MSE]      {m['max_expected_mse']:.2f} m^2;  max ILS error "
          f"{m['max_position_error']:.2f} m;  cap hits {m['blocklength_cap_hits']}")
    fleet = m.get("sil", {}).get("fleet")
    if fleet is not None:
        print(f"  fleet           {fleet['failsafes']} failsafes, {fleet['takeovers']} taken over, "
              f"{fleet['reengagements']} re-engaged, {fleet['vehicles_lost']} lost, "
              f"{fleet['out_of_control_s']:.1f} s out of control")


def _load(args) -> Scenario:
    """The scenario with its --set overrides; --scheme is the override scheme.name (so the
    scheme's options are validated for it)."""
    overrides = list(args.set)
    if getattr(args, "scheme", None):
        overrides.insert(0, f"scheme.name={args.scheme}")
    return load_scenario(args.config, overrides)


def cmd_sim(args) -> int:
    from . import engine
    sc = _load(args)
    slots = args.slots if args.slots is not None else sc.slots
    update, close = _progress(slots, f"sim {sc.name}")
    try:
        res = engine.run(sc, slots=slots, seed=args.seed, traces=args.out is not None,
                         progress=update)
    finally:
        close()
    m = res.metrics.data
    if args.json:
        print(json.dumps(m))
    else:
        print_summary(m)
    if args.out:
        try:
            write_run(Path(args.out), sc, m, res.traces)
        except OSError as err:           # read-only, full, not a directory: the results are above
            print(f"scc: error: --out {args.out}: cannot write the run ({err.strerror or err})",
                  file=sys.stderr)
            return EXIT_CONFIG
        run_figure.draw_after_run(args.out, scenario=sc, traces=res.traces, metrics=m)
    return 0


def cmd_sil(args) -> int:
    from .sil.launch import SilError, run_sil
    sc = _load(args)
    try:
        m = run_sil(args.config, sc, slots=args.slots, seed=args.seed, realtime=args.realtime,
                    out=args.out, overrides=args.set, gcs=args.gcs, insecure=args.insecure,
                    allow_lost=args.allow_lost, secrets=args.secrets, force=args.force,
                    resume=args.resume, progress=not args.json, figure=True, fork=not args.no_fork)
    except SilError as err:
        if err.metrics is not None:
            print(json.dumps(err.metrics)) if args.json else print_summary(err.metrics)
        print(str(err), file=sys.stderr)
        return err.exit_code
    if args.json:
        print(json.dumps(m))
    else:
        print_summary(m)
    return 0


def cmd_check(args) -> int:
    from .check import main as check_main
    return check_main(args)


def cmd_plot(args) -> int:
    try:
        print(run_figure.draw(args.run_dir, args.out))
    except run_figure.RunFigureError as err:
        print(f"scc: error: {err}", file=sys.stderr)
        return EXIT_CONFIG
    return 0


def cmd_limit(args) -> int:
    from .records import CcModel
    from .schemes.limit import limits
    from .world import World
    sc = _load(args)
    world = World.build(sc)
    seed = sc.seed if args.seed is None else args.seed
    lim = limits(world, CcModel.build(world, True), sc.scheme.success_rate, seed, args.samples,
                 args.exact_split)
    slot_s = sc.dynamics.slot_s
    split = "exact" if args.exact_split else "equal"
    rows = [{"uav": x.uav, "window_slots": x.window, "causal_symbols_per_s": x.causal / slot_s,
             "oracle_symbols_per_s": x.oracle / slot_s,
             "thresholds_symbols": [float(v) for v in x.thresholds]} for x in lim]
    causal = sum(r["causal_symbols_per_s"] for r in rows) / len(rows)
    oracle = sum(r["oracle_symbols_per_s"] for r in rows) / len(rows)
    if args.json:
        print(json.dumps({"scenario": sc.name, "success_rate": sc.scheme.success_rate,
                          "split": split, "causal_symbols_per_uav_s": causal,
                          "oracle_symbols_per_uav_s": oracle, "per_uav": rows}))
        return 0
    print(f"{sc.name}: P_req {sc.scheme.success_rate} ({split} split over the links), MSE_req "
          f"{sc.positioning.mse_req_m2:g} m^2, {args.samples:,} sampled slots per UAV_A")
    for r in rows:
        tau = " ".join(f"{v:.0f}" for v in r["thresholds_symbols"][:4])
        print(f"  UAV_A {r['uav']}: window {r['window_slots']} slots, causal "
              f"{r['causal_symbols_per_s']:.2f}, oracle {r['oracle_symbols_per_s']:.2f} "
              f"symbols/s; sense when free at price <= {tau or '-'} (n = 1, 2, ...)")
    print(f"causal limit {causal:.2f} symbols / UAV_A / s, oracle {oracle:.2f}")
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce.runner import main as reproduce_main
    return reproduce_main(args)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", help="scenario YAML (e.g. configs/paper.yaml)")
    p.add_argument("--slots", type=int, default=None, help="number of slots (default: scenario)")
    p.add_argument("--seed", type=int, default=None, help="run seed (default: scenario)")
    p.add_argument("--set", action="append", default=[], metavar="dotted.key=value",
                   help="override a scenario field, e.g. scheme.scaling_factor=0.6")
    p.add_argument("--out", default=None, metavar="DIR", help="write metrics, traces, config")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="scc", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("sim", help="run a scenario in the batch engine")
    _common(sim)
    sim.add_argument("--scheme", choices=schemes.names(), default=None,
                     help="scheduling scheme (default: scenario's scheme.name)")
    sim.set_defaults(func=cmd_sim)
    sil = sub.add_parser("sil", help="run a scenario through the SIL processes")
    _common(sil)
    sil.add_argument("--realtime", action="store_true", help="wall-clock slots instead of lockstep")
    sil.add_argument("--gcs", default=None, metavar="URL",
                     help="forward the fleet's telemetry to a ground station, e.g. udpout:127.0.0.1:14550")
    sil.add_argument("--insecure", action="store_true",
                     help="no MAVLink signing and no Zenoh authentication / access control")
    sil.add_argument("--secrets", default=None, metavar="DIR",
                     help="use (and complete) the secrets in DIR instead of fresh ones in OUT/secrets; "
                          "write them first with python -m scc.sil.secrets to hand them to external processes")
    sil.add_argument("--force", action="store_true", help="overwrite the run that --out holds")
    sil.add_argument("--resume", action="store_true",
                     help="refused with an explanation: only the CC resumes, inside a live run "
                          "(sil.restart: on-failure)")
    sil.add_argument("--allow-lost", action="store_true",
                     help="exit 0 even if a vehicle was lost (default: exit 3)")
    sil.add_argument("--no-fork", action="store_true",
                     help="start every process with its own Python interpreter instead of forking "
                          "them from one that loaded their code once (slower start-up)")
    sil.set_defaults(func=cmd_sil)
    chk = sub.add_parser("check", help="run scenario files and judge their expectations")
    chk.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files (e.g. scenarios/*.yaml)")
    chk.add_argument("--out", default="runs/check", metavar="DIR", help="one run directory per scenario in DIR")
    chk.add_argument("--set", action="append", default=[], metavar="dotted.key=value",
                     help="override a field of every scenario, e.g. expect.service_failure_rate.max=0.001")
    chk.add_argument("--junit", default=None, metavar="FILE", help="write JUnit XML (one testcase per scenario)")
    chk.add_argument("--realtime", action="store_true", help="wall-clock slots instead of lockstep")
    chk.add_argument("--jobs", type=int, default=None, metavar="N",
                     help="scenarios run side by side (default: one per core)")
    chk.set_defaults(func=cmd_check)
    plot = sub.add_parser("plot", help="draw a run's figure (run.png) from its directory")
    plot.add_argument("run_dir", metavar="RUN_DIR", help="a run's --out directory")
    plot.add_argument("--out", default=None, metavar="FILE", help="default: RUN_DIR/run.png")
    plot.set_defaults(func=cmd_plot)
    lim = sub.add_parser("limit", help="the fewest symbols any causal scheme needs (the causal "
                         "limit) and the oracle's, per UAV_A")
    lim.add_argument("config", help="scenario YAML (e.g. configs/paper.yaml)")
    lim.add_argument("--seed", type=int, default=None, help="seed of the channel draws "
                     "(default: scenario)")
    lim.add_argument("--samples", type=int, default=200_000, help="sampled slots per UAV_A")
    lim.add_argument("--set", action="append", default=[], metavar="dotted.key=value",
                     help="override a scenario field, e.g. scheme.success_rate=0.8")
    lim.add_argument("--exact-split", action="store_true", help="price each sensing with its "
                     "target split over the links with the fewest symbols (the split scheme's "
                     "allocation) instead of P^(1/3) each (eq. 52)")
    lim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    lim.set_defaults(func=cmd_limit)
    rep = sub.add_parser("reproduce", help="rebuild the figures and tables of Sec. V")
    rep.add_argument("--out", default="reproduction", metavar="DIR")
    rep.add_argument("--quick", action="store_true", help="10^4-slot sweeps")
    rep.add_argument("--sweep-slots", type=int, default=None, metavar="N",
                     help="slots per sweep point and long run (default 10^6; a reduced budget)")
    rep.add_argument("--workers", type=int, default=None)
    rep.add_argument("--cluster", default=None, metavar="ADDRESS", help="Dask scheduler address")
    rep.add_argument("--resume", action="store_true", help="skip finished experiments")
    rep.set_defaults(func=cmd_reproduce)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if getattr(args, "slots", None) is not None and args.slots < 1:
        print(f"scc: error: --slots must be >= 1 (got {args.slots})", file=sys.stderr)
        return EXIT_CONFIG
    if getattr(args, "sweep_slots", None) is not None and args.sweep_slots < 1:
        print(f"scc: error: --sweep-slots must be >= 1 (got {args.sweep_slots})", file=sys.stderr)
        return EXIT_CONFIG
    if getattr(args, "samples", None) is not None and args.samples < 1:
        print(f"scc: error: --samples must be >= 1 (got {args.samples})", file=sys.stderr)
        return EXIT_CONFIG
    if getattr(args, "jobs", None) is not None and args.jobs < 1:
        print(f"scc: error: --jobs must be >= 1 (got {args.jobs})", file=sys.stderr)
        return EXIT_CONFIG
    if getattr(args, "seed", None) is not None and not 0 <= args.seed < 2**63:
        print(f"scc: error: --seed must be an integer in [0, 2^63) (got {args.seed})", file=sys.stderr)
        return EXIT_CONFIG
    try:
        return args.func(args)
    except ConfigError as err:
        print(f"scc: error: {err}", file=sys.stderr)
        return EXIT_CONFIG
    except GeometryError as err:
        print(f"scc: error: {args.config}: geometry: {err}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        print("scc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

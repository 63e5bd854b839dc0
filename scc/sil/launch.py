"""`scc sil`: start the embedded Zenoh router, the link emulator, the bridges of real endpoints,
one vehicle process per UAV_A (or group), the evaluator and the CC as separate OS processes;
wait for the run; stop everything.

Security is on by default: the launcher writes the run's secrets (``<out>/secrets``, mode 0700:
MAVLink signing keys, Zenoh credentials and the router's access control, its TLS certificate
when it listens on ``tls/``, see :mod:`scc.sil.secrets`) and every process gets its own.
``insecure=True`` (``--insecure``) runs without signing, Zenoh authentication or TLS.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import socket
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import yaml

from .. import atomic, flavours
from ..config import Scenario, scenario_to_dict
from ..events import VEHICLE_KINDS, lockstep_refusal
from ..run_figure import draw_after_run
from ..world import World
from scc.bus import access
from scc.bus.certificates import CertificateError
from scc.bus.tls import TlsPlan, TlsPolicyError
from scc.sil import secrets as run_secrets
from .graph import CC, endpoints_of, external_sil_vehicles, process_graph, with_executable
from .progress import RunProgress
from scc.bus.keys import Keys
from scc.node import warm_up
from scc.mavlink.signing import KeyFileError
from .supervisor import ChildDied, Service, Supervisor, SupervisorError
from scc.bus.session import ZenohEndpoint

EXIT_VEHICLE_LOST = 3


class SilError(RuntimeError):
    """The run failed; the message says why in one line. ``metrics`` holds what was measured
    when the run completed but is not a success (vehicles lost)."""

    def __init__(self, message: str, exit_code: int = 1, metrics: dict | None = None) -> None:
        super().__init__(message)
        self.exit_code, self.metrics = exit_code, metrics


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_pids(path: Path, sup: Supervisor) -> None:
    """``processes.json``: every service's OS process id (operators and tests signal by PID)."""
    atomic.write_text(path, json.dumps({name: sup.pid(name) for name in sup.names()}, indent=1) + "\n")


@dataclass(frozen=True)
class RunOptions:
    """How ``scc sil`` runs, beyond the scenario."""

    slots: int | None = None
    seed: int | None = None
    realtime: bool = False
    out: str | None = None
    timeout_s: float | None = None
    router: str | None = None
    gcs: str | None = None
    insecure: bool = False
    allow_lost: bool = False
    secrets: str | None = None
    force: bool = False
    resume: bool = False
    progress: bool = False
    """Show the progress line on stderr (only ever on a terminal: :mod:`scc.sil.progress`)."""
    fork: bool = True
    """Fork the Python services from one fork server that loaded their code and kernels once
    (:mod:`scc.sil.forkserver`); False (``--no-fork``): each starts its own interpreter."""
    figure: bool = False
    """Draw OUT/run.png once the run's records are final (:mod:`scc.run_figure`)."""


RUN_FILES = ("metrics.json", "traces.npz", "slots.jsonl", "cc.tlog", "processes.json", "config.yaml",
             "cc.checkpoint", "cc.checkpoint.prev", "cc.rows", "cc.ue_errors")
"""What a run leaves in its --out directory (with logs/ and, unless --secrets, secrets/)."""


LOCK_NAME = ".scc-sil.lock"
"""Held (flock) by the launcher for its run's life: a second ``scc sil`` into the same --out
would rewrite the first run's secrets and records under its processes."""


def lock_out(out_dir: Path):
    """Hold ``out_dir`` for this run (the open lock file; closing it, or the launcher's death,
    lets it go). Another run holding it, or an --out that cannot be made, is exit 2 in one line."""
    if out_dir.exists() and not out_dir.is_dir():
        raise SilError(f"sil: --out {out_dir}: not a directory", exit_code=2)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        lock = open(out_dir / LOCK_NAME, "a+")
    except OSError as err:
        raise SilError(f"sil: --out {out_dir}: {err.strerror or err}", exit_code=2) from None
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.seek(0)
        holder = lock.read().strip() or "?"
        lock.close()
        raise SilError(f"sil: --out {out_dir} is in use by another scc sil (pid {holder}); give "
                       f"another --out or wait for it to end", exit_code=2) from None
    lock.seek(0)
    lock.truncate()
    lock.write(f"{os.getpid()}\n")
    lock.flush()
    return lock


def prepare_out(out_dir: Path, opts: RunOptions) -> None:
    """Refuse an --out that holds a run unless --force (start afresh) or --resume (continue)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise SilError(f"sil: --out {out_dir}: not a directory", exit_code=2)
    if opts.resume:
        raise SilError("sil: --resume: a run's processes end with their launcher, so a run cannot "
                       "be continued from outside it; inside a live run the control centre resumes "
                       "from its checkpoint (sil.restart: on-failure, docs/reliability.md). Give "
                       "--force to start afresh", exit_code=2)
    held = [name for name in RUN_FILES[:4] if (out_dir / name).exists()]
    if held and not opts.force:
        raise SilError(f"sil: --out {out_dir} holds a run ({held[0]}); give --force to start it "
                       f"afresh", exit_code=2)
    out_dir.mkdir(parents=True, exist_ok=True)
    probe = out_dir / ".scc-write-probe"
    probe.write_bytes(b"\0" * 4096)           # read-only or full: refused before any process starts
    probe.unlink()
    if opts.force:
        for name in RUN_FILES:
            (out_dir / name).unlink(missing_ok=True)
        for sub in ("logs", "checkpoint") + (() if opts.secrets else ("secrets",)):
            shutil.rmtree(out_dir / sub, ignore_errors=True)


def router_locator(sc: Scenario, router: str | None, insecure: bool = False) -> str:
    """Where the router listens: the caller's choice, ``sil.router_listen``, or a free loopback
    port (``tls/`` under ``sil.tls: on`` or with a given certificate, else ``tcp/``: on loopback
    TLS would only cost time)."""
    tls_on = (sc.sil.tls.mode == "on" or sc.sil.tls.given) and not insecure
    return router or sc.sil.router_listen or f"{'tls' if tls_on else 'tcp'}/127.0.0.1:{free_port()}"


def router_tls(sc: Scenario, opts: RunOptions, locator: str) -> TlsPlan | None:
    """The router's TLS for a run listening on ``locator`` (None: plain text), or exit 2 in one
    line where the locator contradicts ``sil.tls`` (docs/sil.md, "Security")."""
    try:
        return run_secrets.tls_plan(sc, locator, locator, insecure=opts.insecure)
    except TlsPolicyError as err:
        raise SilError(f"sil: {err}", exit_code=2) from None


def vehicle_event_refusal(sc: Scenario, realtime: bool) -> str | None:
    """Why the vehicle processes cannot play the scenario's vehicle events (uav_sim.events),
    or None: a gcs_mode to a mode the simulated vehicles' flavour does not fly, an event of an
    external autopilot (no SIL process hosts it), a flight-phase event in real time (the flight
    phase has no ticks there, and its time counts ticks)."""
    fl = flavours.flavour(sc.sil.autopilot)
    external = {v.uav: i for i, v in enumerate(sc.sil.vehicles) if v.mavlink and v.clock == "wall"}
    for i, ev in enumerate(sc.events):
        if ev.kind not in VEHICLE_KINDS:
            continue
        where = f"events[{i}].{ev.kind}"
        if ev.body.uav in external:
            return (f"{where}.uav: UAV_A {ev.body.uav} is an external autopilot "
                    f"(sil.vehicles[{external[ev.body.uav]}], clock: wall); vehicle events act on "
                    f"simulated vehicles only")
        if ev.during == "takeoff" and realtime:
            return (f"events[{i}].during: takeoff counts the flight phase's lockstep ticks, which a "
                    f"--realtime run does not have; run it in lockstep or give during: mission")
        if ev.kind == "gcs_mode" and fl.mode_named(ev.gcs_mode.mode) is None:
            return (f"{where}.mode: {ev.gcs_mode.mode!r} is not a mode of the {fl.name} vehicles "
                    f"(sil.autopilot); they fly {', '.join(fl.modes)}")
    return None


def run_sil(config_path: str, sc: Scenario, slots: int | None = None, seed: int | None = None,
            realtime: bool = False, out: str | None = None, overrides: list[str] | None = None,
            timeout_s: float | None = None, router: str | None = None, **options) -> dict:
    """Run the SIL and return the CC's metrics (the same keys as `scc sim`)."""
    opts = RunOptions(slots, seed, realtime, out, timeout_s, router, **options)
    for i, v in enumerate(sc.sil.vehicles):
        if v.mavlink and v.clock == "wall" and not opts.realtime:
            raise SilError(f"sil: sil.vehicles[{i}] (UAV_A {v.uav}) is an autopilot on its own clock "
                           f"(clock: wall): it runs only with --realtime", exit_code=2)
    why = (None if opts.realtime else lockstep_refusal(sc.events)) or vehicle_event_refusal(sc, opts.realtime)
    if why is not None:
        raise SilError(f"sil: {why}", exit_code=2)
    locator = router_locator(sc, opts.router, opts.insecure)
    router_tls(sc, opts, locator)                      # refused before anything is written
    out_dir = Path(opts.out or f"runs/sil-{sc.name}")
    lock = lock_out(out_dir)
    try:
        return _run(config_path, sc, opts, out_dir, locator)
    finally:
        lock.close()


def _run(config_path: str, sc: Scenario, opts: RunOptions, out_dir: Path, locator: str) -> dict:
    """The run of :func:`run_sil` in the --out it holds, its router on ``locator``."""
    try:
        prepare_out(out_dir, opts)
    except OSError as err:
        raise SilError(f"sil: --out {out_dir}: {err.strerror or err}", exit_code=2) from None
    resolved = out_dir / "config.yaml"                 # every process reads the same config
    try:
        resolved.write_text(yaml.safe_dump(scenario_to_dict(sc), sort_keys=False))
    except OSError as err:
        raise SilError(f"sil: --out {out_dir}: cannot write config.yaml ({err.strerror or err})",
                       exit_code=2) from None
    services = run_services(str(resolved), sc, opts, out_dir, locator)
    n = opts.slots or sc.slots
    budget = opts.timeout_s or (120 + sc.sil.flight_timeout_s
                                + n * (sc.dynamics.slot_s * 1.5 if opts.realtime else 2.0))
    with RunProgress(out_dir, n, sc.name, tty=None if opts.progress else False) as progress:
        progress.phase("loading the compiled kernels")
        if not opts.fork:
            warm_up(World.build(sc))  # compile once here: the children then load the cache
        starting = progress.starting(len(services))    # from the first process started
        rc = _supervise(sc, services, out_dir, budget, on_spawn=starting,
                        fork_config=str(resolved) if opts.fork else None)
    metrics_path = out_dir / "metrics.json"
    if opts.figure and rc in (0, EXIT_VEHICLE_LOST) and metrics_path.exists():
        draw_after_run(out_dir)       # the records are final: restarts are in metrics.json
    if rc == EXIT_VEHICLE_LOST and metrics_path.exists():
        m = json.loads(metrics_path.read_text())
        raise SilError(f"sil: {m['sil']['fleet']['vehicles_lost']} vehicle(s) lost during the run "
                       f"(see {metrics_path}: sil.fleet)", EXIT_VEHICLE_LOST, m)
    if rc != 0:
        log = out_dir / "logs" / f"{CC}.log"
        last = log.read_text().strip().splitlines()[-1:] if log.exists() else []
        raise SilError(f"sil: the control centre exited with code {rc}: {' '.join(last)}")
    return json.loads(metrics_path.read_text())


def run_services(config_path: str, sc: Scenario, opts: RunOptions, out_dir: Path,
                 locator: str) -> list[Service]:
    """The services of a run as the launcher starts them: the process graph with the run's
    options and, unless ``--insecure``, the run's secrets (written to ``--secrets`` or
    ``OUT/secrets``): the router with its users and access control (``--config``) and, when it
    listens on ``tls/`` (:func:`router_tls`), its certificate; every other process with its own
    credentials, keys and the CA it trusts."""
    plan = router_tls(sc, opts, locator)
    endpoints = endpoints_of(sc)                       # real endpoints: not ours to start
    external = {uav for uav, _, _ in endpoints}
    uav_ids = [j for j in range(1, sc.n_uav + 1) if j not in external]
    services = process_graph(
        config_path, uav_ids, sc.seed if opts.seed is None else opts.seed, locator, str(out_dir),
        opts.realtime, opts.slots, vehicles_per_process=sc.sil.vehicles_per_process,
        endpoints=endpoints)
    services = [_with_cc_options(s, opts) for s in services]
    if sc.sil.restart == "on-failure":
        services = [_restartable(s) for s in services]
    secrets = None
    if not opts.insecure:
        extra = external_sil_vehicles(sc)
        try:
            secrets = run_secrets.write(
                Path(opts.secrets) if opts.secrets else out_dir / "secrets", [*services, *extra],
                Keys(sc.sil.key_prefix), list(range(1, sc.n_uav + 1)), (locator,),
                access.lease_ms(sc.sil.lockstep_timeout_s),
                key_file=Path(sc.sil.signing_key_file) if sc.sil.signing_key_file else None,
                keep=opts.secrets is not None, tls_plan=plan)
        except KeyFileError as err:
            raise SilError(f"sil: sil.signing_key_file: {err}", exit_code=2) from None
        except CertificateError as err:
            raise SilError(f"sil: {err}", exit_code=2) from None
    return with_executable(run_secrets.with_secrets(services, secrets))


def _supervise(sc: Scenario, services: list, out_dir: Path, budget: float,
               on_spawn: Callable[[], None], fork_config: str | None = None) -> int:
    """Start the process graph, wait for the CC (at most ``budget`` s), stop everything; the
    CC's exit code, with the supervisor's restarts recorded in metrics.json. ``on_spawn`` is
    called as each service is started; ``fork_config``: see :class:`Supervisor`."""
    restarts: list[dict] = []

    def restarted(name: str, code: int, n: int) -> None:
        restarts.append({"process": name, "returncode": code, "restart": n})
        write_pids(out_dir / "processes.json", sup)

    sup = Supervisor(max_restarts=sc.sil.max_restarts if sc.sil.restart == "on-failure" else 0,
                     on_restart=restarted, fork_config=fork_config)
    try:
        def spawned() -> None:
            write_pids(out_dir / "processes.json", sup)
            on_spawn()
        sup.start(services, log_dir=out_dir / "logs", on_spawn=spawned)
        rc = sup.wait(CC, timeout_s=budget)
    except ChildDied as err:
        raise SilError(str(err)) from None
    except SupervisorError as err:
        raise SilError(f"sil: {err}") from None
    finally:
        sup.stop()
    metrics_path = out_dir / "metrics.json"
    if restarts and metrics_path.exists():
        record_restarts(metrics_path, restarts)
    return rc


def record_restarts(metrics_path: Path, restarts: list[dict]) -> None:
    """Add the supervisor's restarts to metrics.json (``sil.restarts``), atomically."""
    m = json.loads(metrics_path.read_text())
    m.setdefault("sil", {})["restarts"] = restarts
    atomic.write_text(metrics_path, json.dumps(m, indent=2) + "\n")


def _restartable(service):
    """sil.restart: on-failure: the CC restarts with --resume, vehicle processes with
    --restarted (they fire no scenario event that lay before their first tick)."""
    if service.name == CC:
        return replace(service, restart_args=("--resume",))
    if service.name.startswith("uav-"):
        return replace(service, restart_args=("--restarted",))
    return service


def _with_cc_options(service, opts: RunOptions):
    """The CC's command line with the run's --gcs / --allow-lost."""
    if service.name != CC:
        return service
    extra = (("--gcs", opts.gcs) if opts.gcs else ()) + (("--allow-lost",) if opts.allow_lost else ())
    return replace(service, argv=(*service.argv, *extra))


def operator_endpoint(secrets_dir: Path, locator: str, user: str = access.OPERATOR) -> ZenohEndpoint:
    """How an operator (fault injection, monitoring) or another user joins a secured run."""
    cfg = Path(secrets_dir) / f"zenoh-{user}.json5"
    return ZenohEndpoint(connect=(locator,), config_file=str(cfg) if cfg.exists() else None)

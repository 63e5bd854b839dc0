"""The SIL process graph: which processes run, with which command lines.

:func:`process_graph` is the single source of the command lines. The local
launcher (``scc sil``) starts its services with :class:`~scc.sil.supervisor.Supervisor`
after :func:`with_executable`; ``docker-compose.yml`` is generated from the same
function (:func:`compose_graph`, then :mod:`scc.sil.compose`) so that the two never drift
(``tests/test_compose.py`` checks it).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from scc.sil.supervisor import Service
from scc.bus.session import ROUTER_READY_PREFIX

PYTHON = "python"
"""``argv[0]`` of every service in the graph (the launcher substitutes ``sys.executable``)."""

ROUTER = "router"
LINK_EMULATOR = "link-emulator"
EVALUATOR = "evaluator"
CC = "cc"
"""Service names; vehicles are ``uav-{j}`` (see :func:`uav_service_name`)."""

COMPOSE_IMAGE = "scc-uav-positioning:latest"
ZENOHD_IMAGE = "eclipse/zenoh:1.10.2"
COMPOSE_ROUTER = "router:7447"
"""Where docker-compose's services reach the router (its service name: TLS's certificate names it)."""
COMPOSE_SEED = 2
"""The seed of configs/paper.yaml: the compose run is the scenario as shipped."""
COMPOSE_ROUTER_LISTEN = "0.0.0.0:7447"
"""Inside the compose network only: no port is published to the host."""


def uav_service_name(uav_ids: Sequence[int]) -> str:
    """``uav-3`` for one vehicle, ``uav-1-50`` (first and last) for a process hosting several;
    the service's ``uavs`` says exactly which."""
    ids = list(uav_ids)
    return f"uav-{ids[0]}" if len(ids) == 1 else f"uav-{ids[0]}-{ids[-1]}"


def _check_ids(uav_ids: Sequence[int]) -> list[int]:
    ids = list(uav_ids)
    if not ids:
        raise ValueError("the graph needs at least one UAV_A")
    for j in ids:
        if isinstance(j, bool) or not isinstance(j, int) or j < 1:
            raise ValueError(f"UAV_A ids are integers >= 1, got {j!r}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"duplicate UAV_A ids in {ids}")
    return ids


def bridge_service_name(uav: int) -> str:
    """``bridge-3``: the bridge of the external endpoint flying UAV_A 3."""
    return f"bridge-{uav}"


def endpoints_of(sc) -> list[tuple[int, str, str]]:
    """``(uav, url, clock)`` of the scenario's real MAVLink endpoints (``sil.vehicles``)."""
    return [(v.uav, v.mavlink, v.clock) for v in sc.sil.vehicles if v.mavlink]


def external_sil_vehicles(sc) -> list[Service]:
    """The endpoints that are our own uav_sim on the SIL clock, started by the user, as
    services: they need a vehicle's credentials though the launcher does not start them."""
    return [Service(uav_service_name([v.uav]), ("-",), uavs=(v.uav,))
            for v in sc.sil.vehicles if v.mavlink and v.clock == "sil"]


def process_graph(config_path: str, uav_ids: list[int], seed: int, router: str, out_dir: str,
                  realtime: bool, slots: int | None, *, with_router: bool = True,
                  vehicles_per_process: int = 1,
                  endpoints: Sequence[tuple[int, str, str]] = ()) -> list[Service]:
    """The SIL services in start order.

    Order: ``router`` (only with ``with_router``, i.e. for the local launcher;
    it listens on ``router``), ``link-emulator``, one ``uav-{j}`` per UAV_A
    (or per group of ``vehicles_per_process`` consecutive ids), ``evaluator``,
    ``cc``. ``cc`` is the main service: the run is over when it exits.

    Args:
        config_path: scenario YAML, as the processes will see the path.
        uav_ids: 1-based UAV_A indices to simulate.
        seed: seed of all random streams of the run.
        router: Zenoh locator every process connects to.
        out_dir: run output directory (the CC writes there).
        realtime: pace slots by the wall clock instead of lockstep.
        slots: number of slots (``None``: the scenario's).
        with_router: prepend the embedded router service.
        vehicles_per_process: how many UAV_A one ``uav_sim`` process hosts.
        endpoints: ``(uav, url, clock)`` of real MAVLink endpoints; each gets a ``bridge-{uav}``
            and, on the wall clock (an external autopilot), a ranging ``payload-{uav}``.
    """
    ids = _check_ids(uav_ids) if uav_ids else []
    if not ids and not endpoints:
        raise ValueError("the graph needs at least one UAV_A")
    if slots is not None and (isinstance(slots, bool) or not isinstance(slots, int) or slots < 1):
        raise ValueError(f"slots must be a positive integer or None, got {slots!r}")
    if vehicles_per_process < 1:
        raise ValueError("vehicles_per_process must be >= 1")
    common = ("--config", config_path, "--connect", router, "--seed", str(seed))
    slot_args = () if slots is None else ("--slots", str(slots))
    rt_args = ("--realtime",) if realtime else ()

    services: list[Service] = []
    if with_router:
        services.append(Service(ROUTER, (PYTHON, "-m", "link_emulator.router", "--listen", router),
                                ready_line=ROUTER_READY_PREFIX, persistent=True))
    services.append(Service(LINK_EMULATOR, (PYTHON, "-m", "link_emulator", *common, *slot_args, *rt_args)))
    for uav, url, clock in endpoints:
        truth = ("--truth",) if clock == "wall" else ()
        services.append(Service(bridge_service_name(uav), (
            PYTHON, "-m", "link_emulator.bridge", *common, "--uav", str(uav), "--mavlink", url,
            *truth, *rt_args), uavs=(uav,)))
        if clock == "wall":
            services.append(Service(f"payload-{uav}", (
                PYTHON, "-m", "uav_sim.payload", *common, "--uav", str(uav), *rt_args), uavs=(uav,)))
    for start in range(0, len(ids), vehicles_per_process):
        group = ids[start:start + vehicles_per_process]
        uav_arg = ",".join(str(j) for j in group)
        services.append(Service(
            uav_service_name(group),
            (PYTHON, "-m", "uav_sim", "--config", config_path, "--uav", uav_arg, "--connect", router,
             "--seed", str(seed), *rt_args), uavs=tuple(group)))
    services.append(Service(EVALUATOR, (PYTHON, "-m", "ue_sim", *common)))
    services.append(Service(CC, (PYTHON, "-m", "cc", *common, "--out", out_dir, *slot_args, *rt_args)))
    return services


def with_executable(services: Sequence[Service], executable: str = sys.executable) -> list[Service]:
    """``services`` with a leading ``python`` in argv replaced by ``executable``."""
    return [replace(s, argv=(executable, *s.argv[1:])) if s.argv[0] == PYTHON else s for s in services]


def compose_router(sc) -> tuple[str, str]:
    """``(listen, connect)`` of docker-compose's router: it listens beyond loopback (on the
    compose network, which may span hosts), so over TLS unless ``sil.tls: off``."""
    protocol = "tcp" if sc.sil.tls.mode == "off" else "tls"
    return f"{protocol}/{COMPOSE_ROUTER_LISTEN}", f"{protocol}/{COMPOSE_ROUTER}"


def compose_graph(config_path: str, sc, seed: int = COMPOSE_SEED, router: str | None = None,
                  out_dir: str | None = None, realtime: bool = False,
                  slots: int | None = None) -> list[Service]:
    """The graph's services as docker-compose runs them: no embedded router (the zenohd image),
    the run directory under /runs; no secrets (:func:`scc.sil.compose.compose_services` adds
    them). ``router``: where they connect (default :func:`compose_router`'s)."""
    router = router or compose_router(sc)[1]
    out = out_dir if out_dir is not None else f"/runs/{Path(config_path).stem}"
    endpoints = endpoints_of(sc)
    external = {uav for uav, _, _ in endpoints}
    uav_ids = [j for j in range(1, sc.n_uav + 1) if j not in external]
    return process_graph(config_path, uav_ids, seed, router, out, realtime, slots,
                         with_router=False, vehicles_per_process=sc.sil.vehicles_per_process,
                         endpoints=endpoints)


def _uav_count(config_path: str, uavs: int | None) -> int:
    if uavs is not None:
        return uavs
    try:
        from scc.config import load_scenario
    except ImportError as exc:  # pragma: no cover - the config module is part of the package
        raise SystemExit(f"scc.sil.graph: cannot read {config_path} ({exc}); pass --uavs N") from None
    try:
        return load_scenario(config_path).n_uav
    except Exception as exc:  # noqa: BLE001 - any config problem: ask for an explicit count
        raise SystemExit(f"scc.sil.graph: cannot read the UAV_A count from {config_path} ({exc}); "
                         f"pass --uavs N") from None


def main(argv: list[str] | None = None) -> int:
    """CLI: print the local command lines of a scenario's graph (``--config CFG``)."""
    parser = argparse.ArgumentParser(prog="python -m scc.sil.graph",
                                     description="Print the SIL process graph's command lines.")
    parser.add_argument("--config", metavar="CONFIG", required=True,
                        help="print the local command lines for CONFIG")
    parser.add_argument("--uavs", type=int, help="number of UAV_A (default: from the config)")
    parser.add_argument("--seed", type=int, default=COMPOSE_SEED)
    parser.add_argument("--router", default="tcp/127.0.0.1:7447", help="Zenoh locator")
    parser.add_argument("--out", help="output directory (default runs/<config stem>)")
    parser.add_argument("--slots", type=int)
    parser.add_argument("--realtime", action="store_true")
    args = parser.parse_args(argv)
    if args.uavs is not None and args.uavs < 1:
        parser.error("--uavs must be >= 1")
    n = _uav_count(args.config, args.uavs)
    out = args.out or f"runs/{Path(args.config).stem}"
    for svc in process_graph(args.config, list(range(1, n + 1)), args.seed, args.router, out,
                             args.realtime, args.slots):
        sys.stdout.write(f"{svc.name}: {' '.join(svc.argv)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`scc sil`: start the embedded Zenoh router, the link emulator, one vehicle process per
UAV_A, the evaluator and the CC as separate OS processes; wait for the run; stop everything."""
from __future__ import annotations

import json
import socket
from pathlib import Path

import yaml

from ..config import Scenario, scenario_to_dict
from ..world import World
from .graph import CC, process_graph, with_executable
from .process import warm_up
from .supervisor import ChildDied, Supervisor, SupervisorError


class SilError(RuntimeError):
    pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_pids(path: Path, sup: Supervisor) -> None:
    """``processes.json``: every service's OS process id (operators and tests signal by PID)."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({name: sup.pid(name) for name in sup.names()}, indent=1) + "\n")
    tmp.replace(path)


def run_sil(config_path: str, sc: Scenario, slots: int | None = None, seed: int | None = None,
            realtime: bool = False, out: str | None = None, overrides: list[str] | None = None,
            timeout_s: float | None = None, router: str | None = None) -> dict:
    """Run the SIL and return the CC's metrics (the same keys as `scc sim`)."""
    out_dir = Path(out or f"runs/sil-{sc.name}")
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("metrics.json", "cc.tlog"):
        (out_dir / stale).unlink(missing_ok=True)
    resolved = out_dir / "config.yaml"                 # every process reads the same config
    resolved.write_text(yaml.safe_dump(scenario_to_dict(sc), sort_keys=False))
    router = router or f"tcp/127.0.0.1:{free_port()}"
    endpoints = [(v.uav, v.mavlink) for v in sc.sil.vehicles if v.mavlink]  # not ours to start
    external = {uav for uav, _ in endpoints}
    uav_ids = [j for j in range(1, sc.n_uav + 1) if j not in external]
    services = with_executable(process_graph(
        str(resolved), uav_ids, sc.seed if seed is None else seed, router, str(out_dir),
        realtime, slots, vehicles_per_process=sc.sil.vehicles_per_process, endpoints=endpoints))
    n = slots or sc.slots
    budget = timeout_s or (120 + n * (sc.dynamics.slot_s * 1.5 if realtime else 2.0))
    warm_up(World.build(sc))          # compile once here: the children then load the cache
    sup = Supervisor()
    try:
        sup.start(services, log_dir=out_dir / "logs",
                  on_spawn=lambda: write_pids(out_dir / "processes.json", sup))
        rc = sup.wait(CC, timeout_s=budget)
    except ChildDied as err:
        raise SilError(str(err)) from None
    except SupervisorError as err:
        raise SilError(f"sil: {err}") from None
    finally:
        sup.stop()
    if rc != 0:
        log = out_dir / "logs" / f"{CC}.log"
        last = log.read_text().strip().splitlines()[-1:] if log.exists() else []
        raise SilError(f"sil: the control centre exited with code {rc}: {' '.join(last)}")
    return json.loads((out_dir / "metrics.json").read_text())

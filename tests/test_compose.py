"""docker-compose.yml is valid, is exactly what scc/sil/compose.py generates, and (when a Docker
daemon answers) really runs: `docker-compose up` finishes and its metrics equal `scc sim`."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from scc import engine
from scc.config import load_scenario
from scc.bus import certificates
from scc.bus.tls import TlsFiles, TlsPolicyError
from scc.sil import secrets as run_secrets
from scc.sil.compose import SECRETS, SECRETS_DIR, compose_services, compose_text
from scc.sil.graph import (CC, COMPOSE_IMAGE, COMPOSE_SEED, PYTHON, ROUTER, ZENOHD_IMAGE,
                           process_graph, with_executable)
from tests.test_tls import _verifies

REPO = Path(__file__).resolve().parents[1]
COMPOSE = REPO / "docker-compose.yml"
CONFIG = "configs/paper.yaml"
UAVS = list(range(1, 9))
OUT = "/runs/paper"


@pytest.fixture(scope="module")
def normalised() -> dict[str, Any]:
    """``docker-compose config`` output, parsed."""
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("the docker-compose binary is not installed, cannot validate docker-compose.yml")
    proc = subprocess.run([exe, "-f", str(COMPOSE), "config"], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, f"docker-compose config failed:\n{proc.stderr}"
    data = yaml.safe_load(proc.stdout)
    assert isinstance(data, dict)
    return data


def graph() -> list[Any]:
    return compose_services(CONFIG, load_scenario(REPO / CONFIG))


def test_services_are_exactly_the_graph(normalised: dict[str, Any]) -> None:
    expected = {SECRETS, ROUTER, "link-emulator", *(f"uav-{j}" for j in UAVS), "evaluator", CC}
    assert set(normalised["services"]) == expected
    assert [s.name for s in graph()] == ["link-emulator", *(f"uav-{j}" for j in UAVS), "evaluator", CC]


def test_commands_match_process_graph_with_their_secrets(normalised: dict[str, Any]) -> None:
    services = normalised["services"]
    for svc in graph():
        command = services[svc.name]["command"]
        assert command == list(svc.argv), svc.name
        assert command[command.index("--zenoh-config") + 1] == f"{SECRETS_DIR}/zenoh-{svc.name}.json5"
        signs = svc.name == CC or svc.name.startswith("uav-")
        assert ("--key-file" in command) == signs, svc.name
    router = services[ROUTER]
    assert router["image"] == ZENOHD_IMAGE and "build" not in router
    assert router["command"][:2] == ["-c", f"{SECRETS_DIR}/zenoh-router.json5"]
    # the project's stand-in for the zenohd image runs our router with the same configuration
    assert f"--config {SECRETS_DIR}/zenoh-router.json5" in router["environment"]["ROUTER_MODULE_CMD"]
    assert "ports" not in router                       # the router is not published to the host
    assert services[SECRETS]["command"][:3] == [PYTHON, "-m", "scc.sil.secrets"]


def test_one_image_secrets_first_cc_last(normalised: dict[str, Any]) -> None:
    services = normalised["services"]
    ours = {k: v for k, v in services.items() if k != ROUTER}
    assert {s["image"] for s in ours.values()} == {COMPOSE_IMAGE}
    assert Path(services[SECRETS]["build"]["context"]).resolve() == REPO    # built once
    assert not [k for k, s in ours.items() if k != SECRETS and "build" in s]
    for name, s in services.items():
        if name == SECRETS:
            continue
        assert s["depends_on"][SECRETS]["condition"] == "service_healthy", name
        assert any(v.startswith(f"{SECRETS}:{SECRETS_DIR}") or v.get("target") == SECRETS_DIR
                   if isinstance(v, dict) else v.startswith(f"{SECRETS}:{SECRETS_DIR}")
                   for v in s["volumes"]), name
        if name not in (ROUTER,):
            assert ROUTER in s["depends_on"], name
    assert set(services[CC]["depends_on"]) == set(services) - {CC}


def test_committed_file_is_up_to_date() -> None:
    assert COMPOSE.read_text() == compose_text(CONFIG, load_scenario(REPO / CONFIG)), (
        "docker-compose.yml is stale: run `python -m scc.sil.compose configs/paper.yaml > docker-compose.yml`")
    proc = subprocess.run([sys.executable, "-m", "scc.sil.compose", CONFIG], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == COMPOSE.read_text()


def _option(argv: list[str], flag: str) -> str:
    return argv[argv.index(flag) + 1]


def test_the_router_listens_and_every_service_connects_over_tls() -> None:
    """The committed file (read as YAML, no docker-compose needed): the compose network may span
    hosts, so TLS is on by default there."""
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    assert _option(services[ROUTER]["command"], "--listen") == "tls/0.0.0.0:7447"
    for svc in graph():
        assert _option(services[svc.name]["command"], "--connect") == "tls/router:7447", svc.name
    secrets = services[SECRETS]["command"]
    assert (_option(secrets, "--listen"), _option(secrets, "--connect")) == ("tls/0.0.0.0:7447",
                                                                           "tls/router:7447")


def _write_compose_secrets(out: Path, **changes: str) -> int:
    """The secrets service's own command of the committed file, into ``out``."""
    argv = yaml.safe_load(COMPOSE.read_text())["services"][SECRETS]["command"][3:]
    changes = {"--out": str(out), **changes}
    argv = [changes.get(argv[i - 1], a) if i else a for i, a in enumerate(argv)]
    return run_secrets.main([a for a in argv if a != "--stay"])


def test_the_secrets_service_writes_a_certificate_naming_the_router(tmp_path: Path) -> None:
    # secrets kept from a plain-text run (loopback) gain TLS when the router moves beyond it
    assert _write_compose_secrets(tmp_path, **{"--listen": "tcp/127.0.0.1:7447",
                                               "--connect": "tcp/127.0.0.1:7447"}) == 0
    assert "tls" not in json.loads((tmp_path / "zenoh-router.json5").read_text())["transport"]["link"]
    assert _write_compose_secrets(tmp_path) == 0
    router = json.loads((tmp_path / "zenoh-router.json5").read_text())["transport"]["link"]
    cert = Path(router["tls"]["listen_certificate"]).read_bytes()
    client = json.loads((tmp_path / f"zenoh-{CC}.json5").read_text())["transport"]["link"]
    ca = Path(client["tls"]["root_ca_certificate"]).read_bytes()
    assert _verifies(cert, ca, "router") and not _verifies(cert, ca, "attacker.example")
    assert router["protocols"] == client["protocols"] == ["tls"]
    # --keep (every `up`): the same certificate while it serves; a new one for a new name
    assert _write_compose_secrets(tmp_path) == 0
    assert Path(router["tls"]["listen_certificate"]).read_bytes() == cert
    assert _write_compose_secrets(tmp_path, **{"--connect": "tls/gateway.example:7447"}) == 0
    renewed = Path(router["tls"]["listen_certificate"]).read_bytes()
    ca = Path(client["tls"]["root_ca_certificate"]).read_bytes()
    assert renewed != cert and _verifies(renewed, ca, "gateway.example")
    # one that would run out within a run is made afresh
    short = certificates.new_server(["gateway.example"], days=1)
    TlsFiles.in_dir(tmp_path).write(short)
    assert _write_compose_secrets(tmp_path, **{"--connect": "tls/gateway.example:7447"}) == 0
    assert Path(router["tls"]["listen_certificate"]).read_bytes() not in (short.certificate, renewed)


def test_the_secrets_service_refuses_plain_text_beyond_loopback(tmp_path: Path, capsys) -> None:
    assert _write_compose_secrets(tmp_path, **{"--listen": "tcp/0.0.0.0:7447",
                                               "--connect": "tcp/router:7447"}) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("secrets: error: ") and "beyond loopback" in err[0]
    assert not (tmp_path / "zenoh-router.json5").exists()


def test_compose_sends_plain_text_only_with_the_opt_out() -> None:
    off = load_scenario(REPO / CONFIG, ["sil.tls=off"])
    text = yaml.safe_load(compose_text(CONFIG, off))["services"]
    assert _option(text[ROUTER]["command"], "--listen") == "tcp/0.0.0.0:7447"
    assert _option(text[CC]["command"], "--connect") == "tcp/router:7447"
    with pytest.raises(TlsPolicyError, match="give both tls/ or both tcp/"):
        compose_text(CONFIG, load_scenario(REPO / CONFIG), router="tcp/router:7447")


def test_local_graph_options() -> None:
    services = process_graph("c.yaml", [2, 5], 7, "tcp/127.0.0.1:7500", "runs/x", True, 30,
                             endpoints=[(3, "udpin:0.0.0.0:14550", "wall"), (4, "udpin:0.0.0.0:14551", "sil")])
    by_name = {s.name: s for s in services}
    assert [s.name for s in services] == [ROUTER, "link-emulator", "bridge-3", "payload-3", "bridge-4",
                                          "uav-2", "uav-5", "evaluator", CC]
    assert by_name[ROUTER].argv == (PYTHON, "-m", "link_emulator.router", "--listen", "tcp/127.0.0.1:7500")
    assert by_name[ROUTER].persistent and by_name[ROUTER].ready_line
    common = ("--config", "c.yaml", "--connect", "tcp/127.0.0.1:7500", "--seed", "7")
    assert by_name["link-emulator"].argv == (PYTHON, "-m", "link_emulator", *common, "--slots", "30", "--realtime")
    assert by_name["uav-5"].argv == (
        PYTHON, "-m", "uav_sim", "--config", "c.yaml", "--uav", "5", "--connect", "tcp/127.0.0.1:7500",
        "--seed", "7", "--realtime")
    assert by_name["bridge-3"].argv == (PYTHON, "-m", "link_emulator.bridge", *common, "--uav", "3",
                                        "--mavlink", "udpin:0.0.0.0:14550", "--truth", "--realtime")
    assert "--truth" not in by_name["bridge-4"].argv           # our own vehicle publishes its truth
    assert by_name["payload-3"].argv == (PYTHON, "-m", "uav_sim.payload", *common, "--uav", "3", "--realtime")
    assert by_name["evaluator"].argv == (PYTHON, "-m", "ue_sim", *common)
    assert by_name[CC].argv == (PYTHON, "-m", "cc", *common, "--out", "runs/x", "--slots", "30", "--realtime")
    grouped = process_graph("c.yaml", [1, 2, 3], 1, "tcp/127.0.0.1:7447", "o", False, None,
                            vehicles_per_process=2)
    assert [(s.name, s.argv[s.argv.index("--uav") + 1]) for s in grouped if s.name.startswith("uav")] == [
        ("uav-1-2", "1,2"), ("uav-3", "3")]
    local = with_executable(services, sys.executable)
    assert all(s.argv[0] == sys.executable for s in local)
    for bad in ([], [0], [1, 1]):
        with pytest.raises(ValueError):
            process_graph("c.yaml", bad, 1, "tcp/127.0.0.1:7447", "o", False, None)


def _docker_answers() -> bool:
    if os.environ.get("SCC_COMPOSE_TEST") == "0":          # opt out on a machine with a daemon
        return False
    if shutil.which("docker") is None or shutil.which("docker-compose") is None:
        return False
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _have_images() -> list[str]:
    missing = []
    for image in (ZENOHD_IMAGE, "python:3.11-slim"):
        if subprocess.run(["docker", "image", "inspect", image], capture_output=True).returncode != 0:
            missing.append(image)
    return missing


@pytest.mark.skipif(not _docker_answers(), reason="no Docker daemon answers (CI need not start one)")
def test_compose_really_runs_and_equals_the_batch_engine(tmp_path: Path) -> None:
    """`docker-compose up` of the checked-in file: every container exits, cc with 0, and its
    metrics.json equals `scc sim` of the same scenario and seed. With no registry, the
    eclipse/zenoh image is the project's stand-in (see docs/performance.md)."""
    missing = _have_images()
    if missing:
        pytest.skip(f"images not available offline: {missing} (see docs/performance.md: compose)")
    project = f"scct{int(time.time())}"
    work = tmp_path / "compose"
    shutil.copytree(REPO, work, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "__pycache__"))
    dc = ["docker-compose", "-p", project, "-f", str(work / "docker-compose.yml")]
    os.environ.setdefault("COMPOSE_HTTP_TIMEOUT", "900")   # vfs storage: containers start slowly
    try:
        build = subprocess.run([*dc, "build"], cwd=work, capture_output=True, text=True, timeout=1800)
        assert build.returncode == 0, build.stderr[-2000:]
        t0 = time.monotonic()
        up = subprocess.run([*dc, "up", "--abort-on-container-exit", "--exit-code-from", CC],
                            cwd=work, capture_output=True, text=True, timeout=1200)
        elapsed = time.monotonic() - t0
        assert up.returncode == 0, up.stdout[-3000:]
    finally:
        subprocess.run([*dc, "down", "--volumes"], cwd=work, capture_output=True, timeout=300)
        # the build re-tags the image: remove the old one it left dangling (vfs storage keeps
        # a full copy of every layer, so each leftover costs gigabytes); only our label
        subprocess.run(["docker", "image", "prune", "-f", "--filter",
                        "label=org.opencontainers.image.title=scc-uav-positioning"],
                       capture_output=True, timeout=300)
    m = json.loads((work / "runs" / "paper" / "metrics.json").read_text())
    sc = load_scenario(REPO / CONFIG)
    batch = engine.run(sc, seed=COMPOSE_SEED).metrics.data
    for key in ("schedules", "successes", "service_failure_rate", "max_expected_mse",
                "max_position_error", "rms_position_error"):
        assert m[key] == pytest.approx(batch[key], rel=1e-9, abs=1e-12), key
    print(f"docker-compose up: {elapsed:.1f} s")

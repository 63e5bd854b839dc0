"""docker-compose.yml is valid and is exactly what scc/sil/graph.py generates."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from scc.sil.graph import (CC, COMPOSE_IMAGE, COMPOSE_ROUTER, COMPOSE_SEED, PYTHON, ROUTER, ZENOHD_COMMAND,
                           ZENOHD_IMAGE, compose_text, process_graph, with_executable)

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
    return process_graph(CONFIG, UAVS, COMPOSE_SEED, COMPOSE_ROUTER, OUT, False, None, with_router=False)


def test_services_are_exactly_the_graph(normalised: dict[str, Any]) -> None:
    expected = {ROUTER, "link-emulator", *(f"uav-{j}" for j in UAVS), "evaluator", CC}
    assert set(normalised["services"]) == expected
    assert [s.name for s in graph()] == ["link-emulator", *(f"uav-{j}" for j in UAVS), "evaluator", CC]


def test_commands_match_process_graph(normalised: dict[str, Any]) -> None:
    services = normalised["services"]
    for svc in graph():
        assert services[svc.name]["command"] == list(svc.argv), svc.name
    router = services[ROUTER]
    assert router["image"] == ZENOHD_IMAGE
    assert router["command"] == list(ZENOHD_COMMAND)
    assert "build" not in router


def test_one_image_and_build_context(normalised: dict[str, Any]) -> None:
    services = normalised["services"]
    others = [v for k, v in services.items() if k != ROUTER]
    assert {s["image"] for s in others} == {COMPOSE_IMAGE}
    assert {Path(s["build"]["context"]).resolve() for s in others} == {REPO}
    for name, s in services.items():
        if name == ROUTER:
            continue
        assert ROUTER in s["depends_on"], name
        assert [v for v in s["volumes"] if v.startswith(f"{REPO / 'runs'}:/runs")], name
    # cc starts last, after every other process.
    assert set(services[CC]["depends_on"]) == set(services) - {CC}


def test_committed_file_is_up_to_date() -> None:
    assert COMPOSE.read_text() == compose_text(CONFIG, UAVS), (
        "docker-compose.yml is stale: run `python -m scc.sil.graph --compose configs/paper.yaml > docker-compose.yml`")
    proc = subprocess.run([sys.executable, "-m", "scc.sil.graph", "--compose", CONFIG], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == COMPOSE.read_text()
    proc = subprocess.run([sys.executable, "-m", "scc.sil.graph", "--compose", CONFIG, "--uavs", "8"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert yaml.safe_load(proc.stdout) == yaml.safe_load(COMPOSE.read_text())


def test_local_graph_options() -> None:
    services = process_graph("c.yaml", [2, 5], 7, "tcp/127.0.0.1:7500", "runs/x", True, 30)
    by_name = {s.name: s for s in services}
    assert [s.name for s in services] == [ROUTER, "link-emulator", "uav-2", "uav-5", "evaluator", CC]
    assert by_name[ROUTER].argv == (PYTHON, "-m", "link_emulator.router", "--listen", "tcp/127.0.0.1:7500")
    assert by_name[ROUTER].persistent and by_name[ROUTER].ready_line
    assert by_name["link-emulator"].argv == (
        PYTHON, "-m", "link_emulator", "--config", "c.yaml", "--connect", "tcp/127.0.0.1:7500", "--seed", "7",
        "--slots", "30", "--realtime")
    assert by_name["uav-5"].argv == (
        PYTHON, "-m", "uav_sim", "--config", "c.yaml", "--uav", "5", "--connect", "tcp/127.0.0.1:7500",
        "--seed", "7", "--realtime")
    assert by_name["evaluator"].argv == (
        PYTHON, "-m", "ue_sim", "--config", "c.yaml", "--connect", "tcp/127.0.0.1:7500", "--seed", "7")
    assert by_name[CC].argv == (
        PYTHON, "-m", "cc", "--config", "c.yaml", "--connect", "tcp/127.0.0.1:7500", "--seed", "7",
        "--out", "runs/x", "--slots", "30", "--realtime")
    grouped = process_graph("c.yaml", [1, 2, 3], 1, "tcp/127.0.0.1:7447", "o", False, None,
                            vehicles_per_process=2)
    assert [(s.name, s.argv[s.argv.index("--uav") + 1]) for s in grouped if s.name.startswith("uav")] == [
        ("uav-1_2", "1,2"), ("uav-3", "3")]
    local = with_executable(services, sys.executable)
    assert all(s.argv[0] == sys.executable for s in local)
    for bad in ([], [0], [1, 1]):
        with pytest.raises(ValueError):
            process_graph("c.yaml", bad, 1, "tcp/127.0.0.1:7447", "o", False, None)

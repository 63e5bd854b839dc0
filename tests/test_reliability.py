"""Faults a SIL run must survive, each provoked for real (docs/reliability.md lists them all):
the launcher killed with SIGKILL, a process paused longer than Zenoh's default lease, an --out
that already holds a run, run-time faults on the radio (forced loss, command loss, latency)
and malformed fault commands. Every process signalled here is one this test started (its PID
from the launcher's processes.json, checked to be the launcher's or its fork server's child)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from scc import engine
from scc.config import load_scenario
from scc.bus import lockstep
from scc.bus.keys import Keys
from scc.sil.launch import free_port, operator_endpoint, run_sil
from scc.bus.session import Bus
from tests.conftest import CONFIGS, GROUPED, ROOT, grouped_config
from tests.test_sil_endpoints import write_secrets
from tests.test_sil_lifecycle import alive, run_pids, start, wait_for_slots

K = Keys()


def test_a_killed_launcher_takes_every_child_with_it(tmp_path):
    p = start("--slots", "400", out=tmp_path)
    try:
        wait_for_slots(tmp_path, 3)
        pids = run_pids(tmp_path, p)
        assert "forkserver" in pids                    # the services' parent: it dies first
        os.kill(p.pid, signal.SIGKILL)                 # no clean-up code runs in the launcher
        p.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(alive(pid) for pid in pids.values()):
            time.sleep(0.1)
    finally:
        p.kill()
    assert not [name for name, pid in pids.items() if alive(pid)]
    lines = (tmp_path / "slots.jsonl").read_text().splitlines()
    assert all(json.loads(x)["slot"] == i for i, x in enumerate(lines))   # what was written is valid


def test_a_pause_longer_than_zenohs_default_lease_loses_nothing(tmp_path):
    """A vehicle process stopped for 12 s (Zenoh's default lease is 10 s) in lockstep: its
    session survives (the run's lease is 60 s), the CC waits, and the run still equals the
    batch engine. The CC's watch reports the 12 s of silence (> sil.vehicle_lost_s) as one
    loss of that vehicle, which came back."""
    sc = load_scenario(CONFIGS / "paper.yaml")
    out = tmp_path / "run"
    result: dict = {}

    def pause_uav3() -> None:
        wait_for_slots(out, 5)
        pid = json.loads((out / "processes.json").read_text())["uav-3"]
        os.kill(pid, signal.SIGSTOP)
        time.sleep(12)
        os.kill(pid, signal.SIGCONT)
        result["paused"] = True
    t = threading.Thread(target=pause_uav3, daemon=True)
    t.start()
    m = run_sil(str(CONFIGS / "paper.yaml"), sc, slots=30, out=str(out),
                router=f"tcp/127.0.0.1:{free_port()}", allow_lost=True)
    t.join(timeout=30)
    assert result.get("paused")
    per = m["sil"]["fleet"]["per_vehicle"]
    assert per["3"]["losses"] == 1 and per["3"]["phase"] == "ready"
    assert all(v["losses"] == 0 for j, v in per.items() if j != "3")
    batch = engine.run(sc, slots=30, traces=True)
    tr = np.load(out / "traces.npz")
    np.testing.assert_array_equal(tr["success"], batch.traces["success"])
    assert m["service_failure_rate"] == batch.metrics["service_failure_rate"]


def test_an_out_that_holds_a_run_is_refused_unless_force(tmp_path):
    (tmp_path / "metrics.json").write_text("{}")
    p = subprocess.run([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml", "--slots", "2",
                        "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "holds a run (metrics.json)" in p.stderr and "--force" in p.stderr
    assert (tmp_path / "metrics.json").read_text() == "{}"           # nothing was touched
    p = subprocess.run([sys.executable, "-m", "scc.cli", "sil", "configs/paper.yaml", "--slots", "2",
                        "--out", str(tmp_path), "--force", "--json",
                        "--set", f"sil.vehicles_per_process={GROUPED}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["slots"] == 2
    assert len((tmp_path / "slots.jsonl").read_text().splitlines()) == 2


def operator(router: str, secrets: str, plan: list[tuple[int, dict]]) -> threading.Thread:
    """Put each fault command of ``plan`` once the run reaches its slot."""
    def run() -> None:
        with Bus.connect(operator_endpoint(secrets, router), timeout_s=120) as bus:
            clock = bus.subscribe_queue(K.clock())
            for slot, command in plan:
                while lockstep.decode_clock(clock.get(timeout=300).payload, "clock", 65535).slot < slot:
                    pass
                bus.put_json(K.link_control(), command)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_run_time_radio_faults_act_and_bad_fault_commands_are_refused(tmp_path):
    """Forced loss on every sensing part, then command loss, then a clear, with three malformed
    commands in between: each fault shows in the link counters and in the sensing outcomes,
    the bad commands are dropped and counted, nothing crashes."""
    cfg, sc = grouped_config(tmp_path)
    router = f"tcp/127.0.0.1:{free_port()}"
    secrets = write_secrets(cfg, router, tmp_path / "secrets")
    op = operator(router, secrets, [
        (2, {"forced_loss_rate": 1.0}),
        (2, {"forced_loss_rate": "lots"}), (2, {"flood": True}), (2, {"block": {"uav": True}}),
        (12, {"clear": True, "command_loss_rate": 0.5}),
        (18, {"clear": True})])
    m = run_sil(str(cfg), sc, slots=24, out=str(tmp_path / "run"),
                router=router, secrets=secrets, allow_lost=True)
    op.join(timeout=10)
    link = m["sil"]["link"]
    tr = np.load(tmp_path / "run" / "traces.npz")
    # every part scheduled while the forced loss was on was dropped (slots 3..11 at least)
    assert not tr["success"][3:12].any() and tr["phi"][3:12].any()
    dropped = link["sense_dropped_forced_loss"] + link["sense_dropped_fading"]  # fading counts first
    assert dropped >= 3 * tr["phi"][3:12].sum() and link["sense_dropped_forced_loss"] > 0
    assert link["command_dropped_loss"] > 0 and link["command_delivered"] > 0
    assert link["bad_input"] >= 3 and link["control_applied"] >= 3
    assert tr["success"][19:].any() or not tr["phi"][19:].any()       # back to normal

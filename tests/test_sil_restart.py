"""sil.restart: on-failure, for real: the CC killed with SIGKILL in the middle of a lockstep run
is started again with --resume and continues from its checkpoint (the run still equals the
batch engine, no slot lost or written twice); a killed vehicle process is started again and
its vehicle rejoins (the run goes on degraded and says so). Every process signalled here is
one this test started (its PID from the launcher's processes.json)."""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cc import checkpoint
from scc import engine
from scc.config import load_scenario
from scc.sil.launch import free_port, run_sil
from scc.sil.supervisor import Service, Supervisor
from tests.conftest import CONFIGS, GROUPED, ROOT

SLOTS = 30


def _kill_when(out: Path, name: str, after_slots: int, result: dict) -> threading.Thread:
    def victim() -> None:
        # polled every 10 ms: lockstep runs ~100 slots/s, so a 0.2 s poll could miss the window
        # and kill a CC that had already finished the run
        path, deadline = out / "slots.jsonl", time.monotonic() + 120
        while not (path.exists() and path.read_bytes().count(b"\n") >= after_slots):
            assert time.monotonic() < deadline, f"fewer than {after_slots} slots recorded"
            time.sleep(0.01)
        pid = json.loads((out / "processes.json").read_text())[name]
        os.kill(pid, signal.SIGKILL)
        result["killed"] = pid
    t = threading.Thread(target=victim, daemon=True)
    t.start()
    return t


def _restart_scenario(**sil):
    sc = load_scenario(CONFIGS / "paper.yaml")
    return sc.model_copy(update={"sil": sc.sil.model_copy(update={"restart": "on-failure", **sil})})


def test_a_killed_cc_resumes_from_its_checkpoint_and_the_run_equals_the_batch_engine(tmp_path):
    sc = _restart_scenario(vehicles_per_process=GROUPED)
    out = tmp_path / "run"
    result: dict = {}
    t = _kill_when(out, "cc", 12, result)
    m = run_sil(str(CONFIGS / "paper.yaml"), sc, slots=SLOTS, out=str(out),
                router=f"tcp/127.0.0.1:{free_port()}")
    t.join(timeout=30)
    assert result.get("killed")
    assert m["sil"]["resumes"] == 1
    assert [r["process"] for r in m["sil"]["restarts"]] == ["cc"]
    assert m["sil"]["restarts"][0]["returncode"] == -signal.SIGKILL
    # every slot on record exactly once, in order, each line complete
    lines = (out / "slots.jsonl").read_text().splitlines()
    assert [json.loads(x)["slot"] for x in lines] == list(range(SLOTS))
    # the resumed run is the run that was never interrupted
    batch = engine.run(sc, slots=SLOTS, traces=True)
    tr = np.load(out / "traces.npz")
    for key in ("phi", "success", "symbols", "u", "exp_mse"):
        np.testing.assert_array_equal(tr[key], batch.traces[key], err_msg=key)
    for key in ("schedules", "successes", "service_failure_rate", "max_expected_mse",
                "max_position_error", "rms_position_error"):
        assert m[key] == pytest.approx(batch.metrics[key], rel=1e-12, abs=1e-12), key
    assert np.count_nonzero(tr["ils_err"][1:].sum(axis=1) == 0) == 0    # no slot's UE errors lost
    np.testing.assert_array_equal(tr["pos_err"], batch.traces["pos_err"])  # nor a position error
    log = (out / "logs" / "cc.log").read_text()
    assert "restart 1 of 3" in log and "cc: resumed after slot" in log
    # the resumed CC's first tick asked the evaluator for the errors the dead CC may have lost
    resumed_at = int(log.split("cc: resumed after slot ")[1].split()[0]) + 1
    assert f"ue_sim: a resumed CC at slot {resumed_at}: sent the errors of slots" in (
        out / "logs" / "evaluator.log").read_text()


def test_the_evaluator_sends_errors_again_on_a_repeated_slot_or_a_resumed_ccs_first_tick():
    """A resumed CC either repeats a slot (its checkpoint is older than its last tick) or
    starts after its checkpoint with ``resend``: errors of the slots in between went to the CC
    that died and must come again. An ordinary tick, a sub-tick or the flight phase's must not
    (every slot's errors sent four times over)."""
    from scc.bus.protocol import Tick
    from ue_sim.__main__ import resends
    tick = Tick.decode(Tick(13, resend=True).encode(), "clock")
    assert tick == Tick(13, 0, False, True)
    assert resends(tick, last_tick=12) and resends(Tick(12), last_tick=12)
    assert resends(Tick(5), last_tick=12)
    assert not resends(Tick(13), last_tick=12) and not resends(Tick(12, sub=3), last_tick=12)
    assert not resends(Tick(-1), last_tick=-1) and not resends(Tick(-1, sub=0), last_tick=4)
    assert b"resend" not in Tick(13).encode()                 # the usual tick stays as it was
    with pytest.raises(Exception, match="resend must be true or false"):
        Tick.decode(b'{"slot": 3, "final": false, "resend": 1}', "clock")


def test_a_killed_vehicle_process_restarts_and_its_vehicle_rejoins(tmp_path):
    sc = _restart_scenario()
    out = tmp_path / "run"
    result: dict = {}
    t = _kill_when(out, "uav-3", 3, result)
    m = run_sil(str(CONFIGS / "paper.yaml"), sc, out=str(out),        # 60 slots: time to fly again
                router=f"tcp/127.0.0.1:{free_port()}", allow_lost=True)
    t.join(timeout=30)
    assert result.get("killed")
    assert [r["process"] for r in m["sil"]["restarts"]] == ["uav-3"]
    per = m["sil"]["fleet"]["per_vehicle"]
    # the rebooted vehicle is flown again: done (re-engaged), or (a slow restart on a loaded
    # machine) still in the flight phase the CC runs for it - never left alone
    assert per["3"]["takeovers"] + per["3"]["failsafes"] == 1
    assert per["3"]["phase"] in ("ready", "mode", "arming", "takeoff", "transit"), per["3"]
    assert per["3"]["phase"] != "ready" or per["3"]["reengagements"] == 1
    assert all(v["reengagements"] == 0 and v["takeovers"] == 0 for j, v in per.items() if j != "3")
    assert "3" in m["sil"]["vehicles"]                         # the new process reported at the end
    lines = (out / "slots.jsonl").read_text().splitlines()
    assert [json.loads(x)["slot"] for x in lines] == list(range(sc.slots))
    pids = json.loads((out / "processes.json").read_text())
    assert pids["uav-3"] != result["killed"]                   # the restarted process's PID


def test_a_sigterm_nobody_asked_for_is_a_death_to_restart_and_the_supervisors_own_is_not(tmp_path):
    """Issue 18, item 8: a vehicle process and the CC ended by a SIGTERM from outside close their
    Zenoh session, say so in one line and die by SIGTERM, which the supervisor restarts under
    on-failure (before: exit 143, not restarted, and a Rust panic, "close operation timed out",
    as the one line shown); the supervisor's own SIGTERM at shutdown ends them the same clean
    way, within its grace (no SIGKILL), and restarts nothing. Real router, real processes (the
    CC waits for the vehicles it lacks; the vehicle for ticks), signalled by the PIDs the
    supervisor holds."""
    from scc.sil.graph import CC, ROUTER, process_graph, with_executable
    cfg = str(CONFIGS / "paper.yaml")
    router = f"tcp/127.0.0.1:{free_port()}"
    graph = {s.name: s for s in with_executable(process_graph(
        cfg, [1], 1, router, str(tmp_path / "run"), False, 5))}
    services = [graph[ROUTER], replace(graph["uav-1"], restart_args=("--restarted",)),
                replace(graph[CC], restart_args=("--resume",))]
    seen: list = []
    sup = Supervisor(grace_s=5.0, max_restarts=1, on_restart=lambda *r: seen.append(r))
    (tmp_path / "run").mkdir()
    with sup:
        sup.start(services, env={"PYTHONPATH": str(ROOT)}, log_dir=tmp_path / "logs")
        def watch_until(name: str, ready: str) -> None:
            """The supervisor watching (and restarting) until ``name``'s last start is ready."""
            deadline = time.monotonic() + 60
            while ready not in sup.log_path(name).read_text().split("restart 1 of 1")[-1]:
                assert time.monotonic() < deadline, sup.log_path(name).read_text()
                with pytest.raises(TimeoutError):
                    sup.wait(CC, timeout_s=0.2)
        for name, ready in (("uav-1", "uav_sim [1] ready"), (CC, "cc ready")):
            watch_until(name, ready)                       # its SIGTERM handler is in place
            os.kill(sup.pid(name), signal.SIGTERM)
            while not sup.restarts.get(name):
                with pytest.raises(TimeoutError):
                    sup.wait(CC, timeout_s=0.2)
            watch_until(name, ready)
        assert seen == [("uav-1", -signal.SIGTERM, 1), (CC, -signal.SIGTERM, 1)]
        t0 = time.monotonic()
        sup.stop()
        assert time.monotonic() - t0 < 5.0                        # none waited for its SIGKILL
        assert sup.returncode("uav-1") == sup.returncode(CC) == -signal.SIGTERM
        assert sup.restarts == {"uav-1": 1, CC: 1}
    for name, prog in (("uav-1", "uav_sim"), (CC, "cc")):
        log = sup.log_path(name).read_text()
        assert "panicked" not in log and "Traceback" not in log, log
        assert log.count(f"{prog}: terminated by SIGTERM\n") == 2, log     # outside's, then ours
        assert f"--- supervisor: {name} was killed by SIGTERM; restart 1 of 1" in log


def test_restarts_are_bounded_and_only_crashes_restart(tmp_path, monkeypatch):
    crash = Service("crash", ("sh", "-c", "echo run >> runs.txt; exit 1"), restart_args=())
    # (it outlives start(), which reports a side service that already ended with a result)
    result = Service("result", ("sh", "-c", "sleep 0.5; exit 2"), restart_args=())
    seen = []
    sup = Supervisor(max_restarts=2, on_restart=lambda n, c, k: seen.append((n, c, k)))
    monkeypatch.chdir(tmp_path)        # (the test's own: later tests keep their directory)
    sup.start([crash], log_dir=tmp_path / "logs")
    assert sup.wait("crash", timeout_s=20) == 1                 # the third crash is the result
    assert seen == [("crash", 1, 1), ("crash", 1, 2)]
    assert (tmp_path / "runs.txt").read_text().count("run") == 3
    sup2 = Supervisor(max_restarts=2)
    sup2.start([result], log_dir=tmp_path / "logs")
    assert sup2.wait("result", timeout_s=20) == 2 and sup2.restarts == {}


def test_a_checkpoint_of_another_run_is_refused(tmp_path):
    path = tmp_path / checkpoint.CHECKPOINT
    checkpoint.write(path, {"xbar": np.zeros((2, 6))}, {"seed": 1, "scheme": "proposed"})
    arrays, meta = checkpoint.read(path)
    assert arrays["xbar"].shape == (2, 6) and meta["seed"] == 1
    with pytest.raises(checkpoint.CheckpointError, match="seed = 1, this run has 2"):
        checkpoint.check_matches(meta, {"seed": 2}, path)
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoint.CheckpointError, match="not a readable checkpoint"):
        checkpoint.read(path)


def test_a_checkpoint_keeps_every_array_exactly_and_a_torn_or_damaged_one_is_refused(tmp_path):
    """The checkpoint's own format (cc.checkpoint.encode): dtypes, shapes and values back as
    written; a file cut short (a CC killed in the write) or with one byte changed is refused,
    never read as a different state."""
    path = tmp_path / checkpoint.CHECKPOINT
    arrays = {"xbar": np.arange(12.0).reshape(2, 6) / 7, "counts": np.arange(5, dtype=np.int64),
              "empty": np.zeros(0), "e": np.ones((2, 6, 6), dtype=np.float32)}
    checkpoint.write(path, arrays, {"slot": 7, "fleet": {"1": {"out_s": 0.5}}}, durable=False)
    back, meta = checkpoint.read(path)
    assert meta["slot"] == 7 and meta["fleet"] == {"1": {"out_s": 0.5}} and set(back) == set(arrays)
    for name, value in arrays.items():
        assert back[name].dtype == value.dtype and back[name].shape == value.shape
        np.testing.assert_array_equal(back[name], value)
    data = path.read_bytes()
    for bad in (data[:-1], data[:len(data) // 2], data[:-3] + bytes([data[-3] ^ 1]) + data[-2:],
                data[:20] + bytes([data[20] ^ 0x40]) + data[21:]):
        path.write_bytes(bad)
        with pytest.raises(checkpoint.CheckpointError, match="not a readable checkpoint"):
            checkpoint.read(path)


def test_a_record_file_keeps_what_the_checkpoint_counted(tmp_path):
    f = checkpoint.RecordFile(tmp_path / "r", 3)
    for i in range(5):
        f.append(np.full(3, i, float))
    f.sync()
    f.close()
    g = checkpoint.RecordFile(tmp_path / "r", 3, keep=4)        # the 5th came after the checkpoint
    g.append(np.full(3, 9.0))
    np.testing.assert_array_equal(g.read()[:, 0], [0, 1, 2, 3, 9])
    g.close()
    with pytest.raises(checkpoint.CheckpointError, match="5 records, the checkpoint says 6"):
        checkpoint.RecordFile(tmp_path / "r", 3, keep=6)

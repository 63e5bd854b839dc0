"""Supervisor tests with real child processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from scc.sil.supervisor import ChildDied, NotReady, Service, Supervisor

PY = sys.executable
REPO = Path(__file__).resolve().parents[1]


def py(name: str, code: str, **kw: object) -> Service:
    """A service running ``python -c code``."""
    return Service(name=name, argv=(PY, "-c", textwrap.dedent(code)), **kw)  # type: ignore[arg-type]


SLEEPER = "import time; time.sleep(60)"


def proc_state(pid: int) -> str | None:
    """State letter of ``pid`` from /proc, ``None`` if there is no such process."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None


def gone(pid: int) -> bool:
    """No such process at all (a zombie counts as present)."""
    return proc_state(pid) is None


def dead(pid: int) -> bool:
    """Not running: absent, or a zombie waiting for a reaper that is not us."""
    return proc_state(pid) in (None, "Z")


def test_main_exits_zero_and_stop_leaves_no_children(tmp_path: Path) -> None:
    sup = Supervisor()
    sup.start([py("side", SLEEPER), py("main", "import time; time.sleep(0.3)")], log_dir=tmp_path)
    pids = [sup.pid(n) for n in sup.names()]
    assert sup.wait("main", timeout_s=10) == 0
    assert sup.alive() == ["side"]
    sup.stop(grace_s=2)
    assert sup.alive() == []
    assert sup.returncode("side") == -signal.SIGTERM
    assert all(gone(pid) for pid in pids), "a child is left as a zombie or still running"
    assert (tmp_path / "main.log").exists() and (tmp_path / "side.log").exists()


def test_side_child_dies_first(tmp_path: Path) -> None:
    with Supervisor() as sup:
        sup.start([
            py("uav_sim-3", "import sys, time; time.sleep(0.2); print('bad frame', file=sys.stderr); sys.exit(3)"),
            py("main", SLEEPER),
        ], log_dir=tmp_path)
        with pytest.raises(ChildDied) as info:
            sup.wait("main", timeout_s=10)
        err = info.value
        assert err.name == "uav_sim-3" and err.returncode == 3
        assert err.last_log_lines[-1] == "bad frame"
        msg = str(err)
        assert "\n" not in msg
        assert msg == (f"sil: process 'uav_sim-3' exited with code 3 "
                       f"(see {tmp_path / 'uav_sim-3.log'}): bad frame")
        assert sup.alive() == ["main"]
    assert sup.alive() == []


def test_clean_exit_of_side_child_is_tolerated_but_not_for_persistent(tmp_path: Path) -> None:
    with Supervisor() as sup:
        sup.start([py("evaluator", "pass"), py("main", "import time; time.sleep(0.5)")], log_dir=tmp_path)
        assert sup.wait("main", timeout_s=10) == 0
    with Supervisor() as sup:
        sup.start([py("router", "import time; time.sleep(0.1)", persistent=True), py("main", SLEEPER)],
                  log_dir=tmp_path)
        with pytest.raises(ChildDied, match="'router' exited with code 0"):
            sup.wait("main", timeout_s=10)


def test_ready_line_waits_and_times_out(tmp_path: Path) -> None:
    code = "import sys, time; time.sleep(0.3); print('zenoh router listening on x', file=sys.stderr); time.sleep(60)"
    with Supervisor() as sup:
        t0 = time.monotonic()
        sup.start([py("router", code, ready_line="listening on"), py("main", "pass")], log_dir=tmp_path)
        assert time.monotonic() - t0 >= 0.3
        assert sup.wait("main", timeout_s=10) == 0

    sup = Supervisor()
    with pytest.raises(NotReady, match="'slow' did not print 'never' within 0.3 s"):
        sup.start([py("slow", SLEEPER, ready_line="never")], log_dir=tmp_path, ready_timeout_s=0.3)
    assert sup.alive() == []

    sup = Supervisor()
    with pytest.raises(ChildDied, match="'crash' exited with code 2 .*: oops"):
        sup.start([py("crash", "import sys; print('oops', file=sys.stderr); sys.exit(2)", ready_line="never")], log_dir=tmp_path)


def test_wait_timeout(tmp_path: Path) -> None:
    with Supervisor() as sup:
        sup.start([py("main", SLEEPER)], log_dir=tmp_path)
        with pytest.raises(TimeoutError):
            sup.wait("main", timeout_s=0.2)


def test_stop_is_idempotent_and_kills_stubborn_children(tmp_path: Path) -> None:
    stubborn = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('armed', flush=True); time.sleep(60)"
    sup = Supervisor()
    sup.stop()  # nothing started yet
    sup.start([py("stubborn", stubborn, ready_line="armed"), py("plain", SLEEPER)], log_dir=tmp_path)
    t0 = time.monotonic()
    sup.stop(grace_s=0.5)
    assert 0.4 <= time.monotonic() - t0 < 5
    assert sup.returncode("stubborn") == -signal.SIGKILL
    assert sup.returncode("plain") == -signal.SIGTERM
    sup.stop()
    sup.stop(grace_s=0)
    assert sup.alive() == []


def test_stop_reaches_the_whole_process_group(tmp_path: Path) -> None:
    pidfile = tmp_path / "grandchild.pid"
    code = f"""
        import subprocess, sys, time
        p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        open({str(pidfile)!r}, "w").write(str(p.pid))
        print("spawned", flush=True)
        time.sleep(60)
    """
    with Supervisor() as sup:
        sup.start([py("parent", code, ready_line="spawned")], log_dir=tmp_path)
        grandchild = int(pidfile.read_text())
        assert not dead(grandchild)
    deadline = time.monotonic() + 5
    while not dead(grandchild) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert dead(grandchild)


SCRIPT = """
import sys
from pathlib import Path
from scc.sil.supervisor import Interrupted, Service, Supervisor

log_dir = Path(sys.argv[1])
stubborn = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('armed', flush=True); time.sleep(60)"
sup = Supervisor(grace_s=0.5)
sup.start([
    Service("router", (sys.executable, "-c", "import time; time.sleep(60)"), persistent=True),
    Service("stubborn", (sys.executable, "-c", stubborn), ready_line="armed"),
    Service("cc", (sys.executable, "-c", "import time; time.sleep(60)")),
], log_dir=log_dir)
(log_dir / "pids").write_text(" ".join(str(sup.pid(n)) for n in sup.names()))
try:
    sup.wait("cc", timeout_s=30)
except Interrupted as exc:
    print(f"interrupted {exc.signum} alive={sup.alive()}", flush=True)
    sys.exit(130)
sys.exit(1)
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_to_supervisor_stops_all_children(tmp_path: Path, sig: signal.Signals) -> None:
    script = tmp_path / "run_sup.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([PY, str(script), str(tmp_path)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        pidfile = tmp_path / "pids"
        deadline = time.monotonic() + 10
        while not pidfile.exists() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            time.sleep(0.02)
        time.sleep(0.1)  # let it enter wait() and install its handlers
        pids = [int(p) for p in pidfile.read_text().split()]
        assert len(pids) == 3 and all(not dead(p) for p in pids)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, out
    assert f"interrupted {int(sig)} alive=[]" in out
    # The supervisor reaped them, so they are gone (not zombies of the dead supervisor).
    assert all(dead(p) for p in pids)


def test_router_service_of_the_graph_starts_ready(tmp_path: Path) -> None:
    import socket

    from scc.sil.graph import ROUTER, process_graph, with_executable
    from scc.bus.session import ZenohEndpoint, wait_for_router

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        locator = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    graph = with_executable(process_graph("c.yaml", [1], 1, locator, "out", False, None))
    router = graph[0]
    assert router.name == ROUTER
    with Supervisor(grace_s=2) as sup:
        sup.start([router], env={"PYTHONPATH": str(REPO)}, log_dir=tmp_path)
        wait_for_router(ZenohEndpoint((locator,)), timeout_s=5)
        sup.stop()
        assert sup.returncode(ROUTER) == 0  # clean exit on SIGTERM
    assert (tmp_path / "router.log").read_text().startswith(f"zenoh router listening on {locator}")

"""The fork server (scc.sil.forkserver) behind the supervisor, with real processes: a forked
service is ``python -m MODULE`` in its own session, logs, exit codes and signals as an exec'd
one, and nothing of the fork server is left after a stop."""
from __future__ import annotations

import json
import os
import signal
import sys
import time

import pytest

from scc.sil.supervisor import ChildDied, Service, Supervisor, SupervisorError
from tests.conftest import ROOT

CONFIG = str(ROOT / "configs" / "paper.yaml")
PROBE = "tests.fork_probe"


def probe(name: str, *action: str, **kw) -> Service:
    return Service(name, (sys.executable, "-m", PROBE, *action), **kw)


def report(sup: Supervisor, name: str) -> dict:
    """The probe's JSON line from its log (waits for it)."""
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        lines = sup.log_path(name).read_text().splitlines()
        if lines:
            return json.loads(lines[0])
        time.sleep(0.02)
    raise AssertionError(f"{name} wrote nothing")


def server_pid(sup: Supervisor) -> int:
    """The fork server's PID: the parent of the services it forked."""
    return report(sup, sup.names()[0])["ppid"]


def test_a_forked_service_runs_its_module_in_its_own_session_and_its_exit_code_comes_back(tmp_path):
    with Supervisor(fork_config=CONFIG) as sup:
        sup.start([probe("a", "exit", "7"), probe("b", "stderr", "to the log"),
                   probe("main", "sleep")], log_dir=tmp_path)
        forks = server_pid(sup)
        a, b = report(sup, "a"), report(sup, "b")
        for r in (a, b):
            assert r["ppid"] == forks != os.getpid()           # forked by the server
            assert r["pgid"] == r["sid"] == r["pid"]           # its own session and group
            assert r["name"] == "__main__" and r["preloaded"]  # python -m, the code loaded before
            assert r["stdin"] == ""                            # /dev/null
        assert a["argv"] == ["exit", "7"] and b["argv"] == ["stderr", "to the log"]
        assert a["random"] != b["random"]                      # Python's randomness reseeded
        with open(f"/proc/{a['pid']}/cmdline") as fh:          # ps shows the service, not the server
            assert fh.read().replace("\0", " ").split() == [sys.executable, "-m", PROBE, "exit", "7"]
        deadline = time.monotonic() + 10
        while sup.returncode("a") is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sup.returncode("a") == 7
        assert sup.log_path("b").read_text().splitlines()[1] == "to the log"
    assert sup.alive() == []
    assert not os.path.exists(f"/proc/{forks}")                 # the server is gone too


def test_a_forked_service_killed_by_a_signal_is_reported_so_and_restarted_by_a_fork(tmp_path):
    restarted = []
    with Supervisor(fork_config=CONFIG, max_restarts=1,
                    on_restart=lambda n, c, k: restarted.append((n, c, k))) as sup:
        sup.start([probe("uav-1", "sleep", restart_args=("again",)), probe("main", "sleep")],
                  log_dir=tmp_path)
        first = report(sup, "uav-1")
        os.kill(first["pid"], signal.SIGKILL)
        with pytest.raises(TimeoutError):
            sup.wait("main", timeout_s=1.0)                     # the restart is not a failure
        assert restarted == [("uav-1", -signal.SIGKILL, 1)]
        lines = sup.log_path("uav-1").read_text().splitlines()
        assert lines[1] == "--- supervisor: uav-1 was killed by SIGKILL; restart 1 of 1"
        second = json.loads(lines[2])
        assert second["argv"] == ["sleep", "again"] and second["ppid"] == first["ppid"]
        os.kill(second["pid"], signal.SIGKILL)
        with pytest.raises(ChildDied, match="'uav-1' was killed by SIGKILL"):
            sup.wait("main", timeout_s=10)
        main = report(sup, "main")
    assert sup.returncode("main") == -signal.SIGTERM             # stop() reached its group
    assert not os.path.exists(f"/proc/{main['pid']}")


def test_other_commands_are_still_executed_and_a_fork_server_that_cannot_start_says_why(tmp_path):
    with Supervisor(fork_config=CONFIG) as sup:
        sup.start([Service("shell", ("sh", "-c", "echo $PPID; sleep 60")), probe("main", "exit", "0")],
                  log_dir=tmp_path)
        assert sup.wait("main", timeout_s=20) == 0
        deadline = time.monotonic() + 10
        while not sup.log_path("shell").read_text() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert int(sup.log_path("shell").read_text()) == os.getpid()   # exec'd by us
    bad = Supervisor(fork_config=str(tmp_path / "missing.yaml"))
    with pytest.raises(SupervisorError, match=r"the fork server exited before it was ready "
                                              r"\(see .*forkserver\.log\): .*missing\.yaml"):
        bad.start([probe("main", "exit", "0")], log_dir=tmp_path / "bad")
    assert bad.alive() == []

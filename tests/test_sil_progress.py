"""The progress line of `scc sil` (scc/sil/progress.py), without a terminal: an injected stream
and isatty flag, a fake clock, and the files a run writes (the CC's log, slots.jsonl)."""
import io
import json
import threading
import time
from types import SimpleNamespace

import pytest

from cc.fleet import Phase
from cc.fleet_commands import FLIGHT_PROGRESS_S, FLIGHT_REPORT_S, FleetCommands
from scc import cli
from scc.node import CC_READY, flight_report, read_flight_report
from scc.sil import launch, progress
from scc.sil.progress import RunProgress, hms


class FakeClock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def last_line(stream: io.StringIO) -> str:
    """What a terminal would show now: the text after the last carriage return."""
    return stream.getvalue().rsplit("\r", 1)[-1].replace("\x1b[K", "")


def append(path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(text)


def slot_lines(first: int, n: int) -> str:
    return "".join(json.dumps({"slot": t, "scheduled": []}) + "\n" for t in range(first, first + n))


def test_nothing_is_written_off_a_terminal(tmp_path):
    append(tmp_path / "slots.jsonl", slot_lines(0, 3))
    for stream, tty in ((io.StringIO(), None), (Terminal(), False)):   # a pipe; --json
        with RunProgress(tmp_path, 10, "paper", stream=stream, tty=tty) as p:
            p.phase("starting the processes")
            p.poll()
        assert stream.getvalue() == ""


def test_a_terminal_sees_the_phase_the_flight_and_slot_k_of_n(tmp_path):
    """Hand-derived: slots 1-3 seen at t = 10 s, slots 4-5 (and half of the 6th line) at
    t = 14 s: 0.5 slot/s, 5 slots left, ~0:10 left; elapsed from t = 0."""
    clock, term = FakeClock(), Terminal()
    p = RunProgress(tmp_path, 10, "paper", stream=term, clock=clock, width=200)
    p.phase("starting the processes", 3)
    p.poll()
    assert last_line(term) == "scc sil paper: starting the processes: 0 of 3; elapsed 0:00"
    log = tmp_path / "logs" / "cc.log"
    p.started()
    p.started()
    p.poll()
    assert last_line(term) == "scc sil paper: starting the processes: 2 of 3; elapsed 0:00"
    append(log, CC_READY + "\n")
    p.poll()
    assert "connecting to the vehicles" in last_line(term)
    append(log, flight_report(3, 8, "UAV_A 4 takeoff (mode GUIDED, armed)") + "\n")
    clock.t = 7.0
    p.poll()
    assert last_line(term) == ("scc sil paper: flight phase: vehicles ready 3 of 8, waiting for "
                               "UAV_A 4 takeoff (mode GUIDED, armed); elapsed 0:07")
    clock.t = 10.0
    append(tmp_path / "slots.jsonl", slot_lines(0, 3))
    p.poll()
    assert last_line(term) == "scc sil paper: slot 3 of 10; elapsed 0:10, left --"
    clock.t = 14.0
    append(tmp_path / "slots.jsonl", slot_lines(3, 2) + '{"slot": 5, "sched')   # mid-write
    p.poll()
    assert last_line(term) == "scc sil paper: slot 5 of 10; elapsed 0:14, left ~0:10"
    append(tmp_path / "slots.jsonl", 'uled": []}\n' + slot_lines(6, 4))
    p.poll()
    assert last_line(term).startswith("scc sil paper: slot 10 of 10, finishing")
    p.stop()
    assert term.getvalue().endswith("\r\x1b[K")                 # the line is cleared


def test_an_earlier_attempts_log_lines_are_not_news(tmp_path):
    append(tmp_path / "logs" / "cc.log", CC_READY + "\n" + flight_report(8, 8) + "\n")
    term = Terminal()
    p = RunProgress(tmp_path, 10, stream=term, width=200)
    p.phase("starting the processes")
    p.poll()
    assert "starting the processes" in last_line(term)


def test_a_resumed_cc_that_cuts_slots_jsonl_is_counted_again(tmp_path):
    term, path = Terminal(), tmp_path / "slots.jsonl"
    p = RunProgress(tmp_path, 30, stream=term, width=200)
    append(path, slot_lines(0, 12))
    p.poll()
    assert "slot 12 of 30" in last_line(term)
    path.write_text(slot_lines(0, 9))                           # cut to the checkpoint
    p.poll()
    assert "slot 9 of 30" in last_line(term)


def test_the_line_follows_a_slots_jsonl_being_written(tmp_path, monkeypatch):
    """The display's own thread against a writer appending a slot every few milliseconds."""
    monkeypatch.setattr(progress, "POLL_S", 0.005)
    term, path, seen = Terminal(), tmp_path / "slots.jsonl", []

    def write() -> None:
        for t in range(20):
            append(path, slot_lines(t, 1))
            time.sleep(0.01)
    with RunProgress(tmp_path, 20, "paper", stream=term, width=200):
        writer = threading.Thread(target=write)
        writer.start()
        writer.join()
        deadline = time.monotonic() + 5
        while "slot 20 of 20" not in last_line(term) and time.monotonic() < deadline:
            time.sleep(0.01)
        seen = [s for s in term.getvalue().split("\r") if s.startswith("scc sil paper: slot")]
    assert "slot 20 of 20" in seen[-1]
    assert len({s.split(";")[0] for s in seen}) > 3           # it moved as the file grew


def test_long_lines_fit_the_terminal(tmp_path):
    p = RunProgress(tmp_path, 10, "paper", stream=Terminal(), width=40)
    p.phase("x" * 100)
    assert len(p.line()) == 40 and p.line().endswith("…")
    assert hms(59.6) == "1:00" and hms(3725) == "1:02:05"


def test_the_ccs_flight_report_is_what_the_display_reads():
    assert read_flight_report(flight_report(3, 8, "UAV_A 4 takeoff (mode GUIDED, armed)")) == \
        (3, 8, "UAV_A 4 takeoff (mode GUIDED, armed)")
    assert read_flight_report(flight_report(8, 8) + "\n") == (8, 8, "")
    assert read_flight_report("cc: UAV_A 3: PreArm: GPS") is None


def test_the_cc_reports_the_flight_when_the_count_changes(capsys):
    """FleetCommands.report_flight: a line when the number of ready vehicles changed (not more
    often than FLIGHT_PROGRESS_S), every FLIGHT_REPORT_S regardless, and at the end."""
    views = {1: SimpleNamespace(phase=Phase.TAKEOFF), 2: SimpleNamespace(phase=Phase.TRANSIT)}
    cc = SimpleNamespace(fleet=SimpleNamespace(views=views, waiting_for=lambda: "UAV_A 1 ..."),
                         last_report=0.0, reported_ready=None)

    def report(wall, final=False):
        FleetCommands.report_flight(cc, wall, final)
        return [read_flight_report(ln) for ln in capsys.readouterr().err.splitlines()]
    assert report(FLIGHT_PROGRESS_S / 2) == []                 # too soon after the last
    assert report(FLIGHT_PROGRESS_S) == [(0, 2, "UAV_A 1 ...")]
    assert report(FLIGHT_PROGRESS_S * 3) == []                 # nothing changed
    views[2].phase = Phase.READY
    assert report(FLIGHT_PROGRESS_S * 4) == [(1, 2, "UAV_A 1 ...")]
    assert report(FLIGHT_PROGRESS_S * 4 + FLIGHT_REPORT_S) == [(1, 2, "UAV_A 1 ...")]
    views[1].phase = Phase.READY
    assert report(FLIGHT_PROGRESS_S * 4 + FLIGHT_REPORT_S + 0.01, final=True) == [(2, 2, "UAV_A 1 ...")]


@pytest.mark.parametrize("argv,shown,fork", [([], True, True), (["--json"], False, True),
                                             (["--no-fork"], True, False)])
def test_scc_sil_asks_for_the_line_unless_json_and_always_for_the_figure(monkeypatch, tmp_path,
                                                                          argv, shown, fork):
    got = {}

    def run_sil(*_a, **kw):
        got.update(kw)
        return {"scenario": "paper"}
    monkeypatch.setattr(launch, "run_sil", run_sil)
    monkeypatch.setattr(cli, "print_summary", lambda m: None)
    assert cli.main(["sil", "configs/paper.yaml", "--out", str(tmp_path), *argv]) == 0
    assert (got["progress"], got["figure"], got["fork"]) == (shown, True, fork)

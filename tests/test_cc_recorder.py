"""The CC's run recorder (cc.recorder): records as the run goes, the checkpoint a resume cuts
them back to, and the final metrics and traces with the evaluator's errors merged in."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from cc.counters import SilCounters
from cc.recorder import Recorder, RunState, row_layout, sil_section
from cc.service import ControlCentre
from scc.config import load_scenario, with_scheme
from scc.cc_core import CcCore
from scc.node import ProcessError
from tests.conftest import CONFIGS

IDENTITY = {"scenario": "paper", "seed": 3, "realtime": False}


def _slot(rec, core, t):
    w = core.world
    core.plan(t, np.ones(w.n_beacon))
    core.close(np.zeros(w.n_uav, bool), np.zeros((w.n_uav, 3)), np.zeros((w.n_uav, 4)))
    rec.record_slot(t, core, 1.0)


class Log:
    """The telemetry log as the recorder sees it: what it was asked to do, in order."""

    def __init__(self) -> None:
        self.calls = []

    def flush(self) -> None:
        self.calls.append("flush")

    def sync(self) -> None:
        self.calls.append("sync")


def _state(resumes=0):
    return RunState(seq=17, prelude_s=2.5, flight_s=2.5, link_counts={"sent": 4}, fleet={}, resumes=resumes)


def test_finish_merges_the_evaluators_errors_and_keeps_the_truth_out(tmp_path, paper_world):
    rec = Recorder(tmp_path, paper_world, IDENTITY, resume=False)
    core, tally = CcCore(paper_world), SilCounters()
    errs = np.arange(paper_world.n_ue, dtype=float)
    pos = 100.0 + np.arange(paper_world.n_uav, dtype=float)
    rec.on_ue_errors(1, errs, pos)
    rec.on_ue_errors(9, errs + 1, pos + 1)            # past the run's slots: not in the traces
    for t in range(3):
        _slot(rec, core, t)
        rec.commit(t, core, tally, _state(), Log(), wall=float(t))
    summary = {"slots": 3, "max_position_error": 7.5, "sum_err2": 12.0, "err_count": 3}
    m = rec.finish(3, core, 3, summary, {"mode": "lockstep"})
    assert m["max_position_error"] == 7.5 and m["rms_position_error"] == 2.0
    assert json.loads((tmp_path / "metrics.json").read_text())["sil"] == {"mode": "lockstep"}
    with np.load(tmp_path / "traces.npz") as tr:
        assert "x" not in tr.files and tr["phi"].shape == (3, paper_world.n_uav)
        np.testing.assert_array_equal(tr["ils_err"][1], errs)
        np.testing.assert_array_equal(tr["pos_err"][1], pos)     # the UAV_A's, not the UEs'
        assert not tr["ils_err"][[0, 2]].any() and not tr["pos_err"][[0, 2]].any()
        np.testing.assert_array_equal(tr["u"][2], core.last_close.u)
    lines = (tmp_path / "slots.jsonl").read_text().splitlines()
    assert [json.loads(line)["slot"] for line in lines] == [0, 1, 2]


def test_a_resume_cuts_the_records_to_the_checkpoint_and_restores_the_state(tmp_path, paper_world):
    rec = Recorder(tmp_path, paper_world, IDENTITY, resume=False)
    core, tally = CcCore(paper_world), SilCounters()
    for t in range(2):
        _slot(rec, core, t)
        tally.count("bad_input")
        rec.commit(t, core, tally, _state(resumes=1), Log(), wall=float(t))
    xbar = core.state.xbar.copy()
    _slot(rec, core, 2)                               # slot 2 on record, killed before its commit
    again = Recorder(tmp_path, paper_world, IDENTITY, resume=True)
    core2, tally2 = CcCore(paper_world), SilCounters()
    state = again.restore(core2, tally2)
    assert core2.slot == 1 and state.resumes == 2 and state.seq == 17
    assert tally2.rejected == {"bad_input": 2}
    np.testing.assert_array_equal(core2.state.xbar, xbar)
    assert len((tmp_path / "slots.jsonl").read_text().splitlines()) == 2
    assert again.row_file.count == 2
    again.close()


def test_a_resume_keeps_the_evaluators_errors_that_came_after_the_checkpoint(tmp_path, paper_world):
    """The evaluator sends a slot's errors again only when a slot repeats: errors received after
    the last checkpoint (the CC killed before its next tick) must survive the resume."""
    rec, core = Recorder(tmp_path, paper_world, IDENTITY, resume=False), CcCore(paper_world)
    errs = np.linspace(1.0, 2.0, paper_world.n_ue)
    _slot(rec, core, 0)
    pos = np.linspace(3.0, 4.0, paper_world.n_uav)
    rec.on_ue_errors(0, errs, pos)
    rec.commit(0, core, SilCounters(), _state(), Log(), wall=0.0)
    rec.on_ue_errors(1, errs * 2, pos * 2)            # after the checkpoint
    with open(tmp_path / "cc.ue_errors", "ab") as f:
        f.write(b"\0" * 12)                           # and a record cut short by the kill
    again = Recorder(tmp_path, paper_world, IDENTITY, resume=True)
    assert sorted(again.ue_errors) == [0, 1]
    np.testing.assert_array_equal(again.ue_errors[1], np.concatenate([errs, pos]) * 2)
    assert again.error_file.count == 2
    again.close()


def test_a_resume_of_another_run_is_refused_in_one_line(tmp_path, paper_world):
    rec, core = Recorder(tmp_path, paper_world, IDENTITY, resume=False), CcCore(paper_world)
    _slot(rec, core, 0)
    rec.commit(0, core, SilCounters(), _state(), Log(), wall=0.0)
    with pytest.raises(ProcessError, match="--resume: .*seed = 3, this run has 4"):
        Recorder(tmp_path, paper_world, {**IDENTITY, "seed": 4}, resume=True)



def _identity(sc, seed: int, n_uav: int = 8, realtime: bool = False) -> dict:
    """The identity the CC service gives its recorder (ControlCentre.run_identity) for a run
    of ``sc`` with ``seed``, a fleet of ``n_uav`` and the clock ``realtime``."""
    cc = SimpleNamespace(sc=sc, ctx=SimpleNamespace(seed=seed), w=SimpleNamespace(n_uav=n_uav, n_ue=15),
                         clock=SimpleNamespace(realtime=realtime))
    return ControlCentre.run_identity(cc)


def test_the_ccs_run_identity_tells_every_other_run_apart(tmp_path, paper, paper_world):
    """A checkpoint written by the CC of one run is refused by the CC of a run that differs in
    the seed, the scheme, the scenario, the fleet or the clock (it would continue another run's
    random streams and state as if they were its own), and taken by the same run."""
    rec, core = Recorder(tmp_path, paper_world, _identity(paper, 3), resume=False), CcCore(paper_world)
    _slot(rec, core, 0)
    rec.commit(0, core, SilCounters(), _state(), Log(), wall=0.0)
    rec.close()
    others = {"seed": _identity(paper, 4), "scheme": _identity(with_scheme(paper, "periodic"), 3),
              "scenario": _identity(load_scenario(CONFIGS / "link_blocking.yaml"), 3),
              "n_uav": _identity(paper, 3, n_uav=9), "realtime": _identity(paper, 3, realtime=True)}
    for key, identity in others.items():
        with pytest.raises(ProcessError, match=f"--resume: .*checkpoint of a run with {key} = "):
            Recorder(tmp_path, paper_world, identity, resume=True)
    Recorder(tmp_path, paper_world, _identity(paper, 3), resume=True).close()

def test_the_row_layout_leaves_out_the_truth_and_the_evaluators_field(paper_world):
    names = [k for k, _, _ in row_layout(paper_world).fields]
    assert "x" not in names and "ils_err" not in names and "pos_err" not in names
    assert {"phi", "success", "u", "exp_mse"} <= set(names)


def test_sil_section_reports_real_time_figures_only_in_real_time():
    tally = SilCounters(compute_ms=[1.0, 3.0], reports_ms=[20.0], u_ready_ms=[30.0, 150.0], deadline_misses=1)
    rt = sil_section("realtime", tally, 0, 1.0, 2.0, {}, {}, None, {}, {"frame_bad_crc": 2})
    assert rt["u_ready_ms"]["max"] == 150.0 and rt["reports_in_ms"]["in_time"] == 1
    assert rt["reports_in_ms"]["slots"] == 2 and rt["cc_compute_ms_median"] == 2.0
    assert rt["rejected"] == {"frame_bad_crc": 2} and rt["deadline_misses"] == 1
    ls = sil_section("lockstep", tally, 0, 1.0, 2.0, {}, {}, None, {}, {})
    assert ls["u_ready_ms"] is None and ls["reports_in_ms"] is None


def test_records_are_fsynced_once_a_second_of_wall_time_and_at_the_last_slot(tmp_path, paper_world,
                                                                             monkeypatch):
    """Slots at wall 0, 0.4, 0.8, 1.1, 1.5, 1.9 (the last final): fsync at 0 (the first), 1.1
    (a second after it) and 1.9 (final); in between the log is only flushed and the checkpoint
    written without fsync. A killed CC still resumes from the last checkpoint written."""
    import os

    from cc import checkpoint, recorder
    synced, flags = [], []
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd))
    real_write = checkpoint.write
    monkeypatch.setattr(recorder.checkpoint, "write",
                        lambda *a, durable=True: (flags.append(durable), real_write(*a, durable=durable)))
    rec = Recorder(tmp_path, paper_world, IDENTITY, resume=False)
    core, tally, log = CcCore(paper_world), SilCounters(), Log()
    walls = [0.0, 0.4, 0.8, 1.1, 1.5, 1.9]
    for t, wall in enumerate(walls):
        _slot(rec, core, t)
        rec.commit(t, core, tally, _state(), log, wall=wall, final=t == len(walls) - 1)
    assert log.calls == ["sync", "flush", "flush", "sync", "flush", "sync"]
    assert flags == [True, False, False, True, False, True]
    assert len(synced) >= 3 * 3                          # three record files at each sync
    again = Recorder(tmp_path, paper_world, IDENTITY, resume=True)
    assert again.restore(CcCore(paper_world), SilCounters()).seq == 17
    assert again.row_file.count == len(walls)


def test_a_resume_after_the_runs_end_takes_its_metrics_and_nothing_else(tmp_path, paper_world):
    """Killed after metrics.json: the resumed CC has nothing to run (it must not wait for
    vehicles that ended with the run); killed before it, or with slots left: it runs on."""
    rec = Recorder(tmp_path, paper_world, IDENTITY, resume=False)
    core, tally = CcCore(paper_world), SilCounters()
    for t in range(3):
        _slot(rec, core, t)
        rec.commit(t, core, tally, _state(), Log(), wall=float(t), final=t == 2)
    again = Recorder(tmp_path, paper_world, IDENTITY, resume=True)
    assert again.finished_metrics(3) is None                  # no metrics.json yet: the end is left
    summary = {"slots": 3, "max_position_error": 1.0, "sum_err2": 3.0, "err_count": 3}
    m = rec.finish(3, core, 3, summary, {"mode": "lockstep"})
    again = Recorder(tmp_path, paper_world, IDENTITY, resume=True)
    assert again.finished_metrics(3) == json.loads(json.dumps(m))
    assert again.finished_metrics(4) is None                  # a longer run: slot 3 is left

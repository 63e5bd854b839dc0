"""The picture of a run (scc/run_figure/, `scc plot`): where the event bands and the raster's
markers are on the time axis (hand-derived), how long runs are binned, and that a figure never
costs a run its data or exit code. (That `scc sim --out` writes run.png, a PNG of the figure's
size, is checked by tests/test_cli.py's run of it.)"""
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from matplotlib.collections import PathCollection

from scc import cli, engine, run_figure as rf
from scc.config import load_scenario, scenario_from_dict, scenario_to_dict
from scc.events import Event
from scc.link_faults import SensingFaults
from scc.world import World
from tests.conftest import CONFIGS, ROOT

PNG = b"\x89PNG\r\n\x1a\n"
EVENTS = [{"at_s": 30, "duration_s": 8, "command_outage": {"uav": 4}},
          {"at_s": 45, "sensing_loss": {"beacon": 2, "probability": 0.5}},
          {"at_s": 12, "gcs_mode": {"uav": 3, "mode": "LOITER"}},
          {"at_s": 5, "during": "takeoff", "gcs_mode": {"uav": 1, "mode": "LOITER"}}]


def with_events(sc, events=EVENTS, **top):
    data = scenario_to_dict(sc)
    data.update(events=events, **top)
    return scenario_from_dict(data)


def png_size(path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (which a valid PNG has first)."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG and head[12:16] == b"IHDR", "not a PNG"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def periodic_run(tmp_path_factory):
    """A 60-slot periodic run (senses slots 0, 7, 14, ...) in a run directory whose config
    holds the events (the batch engine runs only sensing-link events: the run is without them,
    the figure only places them)."""
    plain = load_scenario(CONFIGS / "paper.yaml", ["scheme.name=periodic"])
    sc = with_events(plain)
    res = engine.run(plain, slots=60, traces=True)
    out = tmp_path_factory.mktemp("run")
    cli.write_run(out, sc, res.metrics.data, res.traces)
    return out, sc, res.traces


# ---- the time axis --------------------------------------------------------------------------------
def test_event_bands_are_the_events_windows_in_seconds():
    """[at_s, at_s + duration_s), to the run's end without a duration, an instant where it
    starts; takeoff events are not on the slot axis. (A band from at_s to duration_s, or one
    slot late, fails.)"""
    events = [Event.model_validate(e) for e in EVENTS]
    mode = rf.Band(12.0, 12.0, "gcs_mode UAV_A 3 (LOITER)")
    assert rf.event_bands(events, slots=60, slot_s=1.0) == [
        rf.Band(30.0, 38.0, "command_outage UAV_A 4"), rf.Band(45.0, 60.0, "sensing_loss UAV_B 2"),
        mode]
    assert rf.event_bands(events, slots=100, slot_s=0.5) == [      # seconds, whatever the slot
        rf.Band(30.0, 38.0, "command_outage UAV_A 4"), rf.Band(45.0, 50.0, "sensing_loss UAV_B 2"),
        mode]
    assert rf.takeoff_notes(events) == ["gcs_mode UAV_A 1 (LOITER) at 5 s"]
    burst = Event.model_validate({"at_s": 2, "duration_s": 3, "burst_loss": {
        "uav": 2, "link": "command", "p": 0.1, "r": 0.5}})
    assert rf.event_bands([burst], 10, 1.0) == [rf.Band(2.0, 5.0, "burst_loss UAV_A 2 (command)")]


@pytest.mark.parametrize("slot_s", [1.0, 0.5])
def test_the_slots_inside_a_band_are_the_slots_the_event_holds(paper, slot_s):
    """A sensing block over [30, 38) holds slots 30 .. 37 at 1 s slots (60 .. 75 at 0.5 s),
    as the radio and the batch engine apply it (scc.link_faults); the raster draws them at
    t + 1/2 slot, inside the band, and the band covers their cells [t dt, (t + 1) dt) and no
    other. (A sensing drawn at its slot's end, (t + 1) dt, would put slot 37 on the band's edge
    and none at 30: it fails.)"""
    sc = with_events(paper, [{"at_s": 30, "duration_s": 8, "sensing_block": {"uav": 4}}],
                     dynamics={**scenario_to_dict(paper)["dynamics"], "slot_s": slot_s},
                     slots=int(60 / slot_s))
    held = np.flatnonzero(SensingFaults(World.build(sc)).blocked(0, sc.slots)[:, 3]).tolist()
    assert held == list(range(int(30 / slot_s), int(38 / slot_s)))
    (band,) = rf.event_bands(sc.events, sc.slots, slot_s)
    centres = rf.slot_centres(sc.slots, slot_s)
    assert [t for t in range(sc.slots) if band.start_s <= centres[t] < band.end_s] == held
    cells = [t for t in range(sc.slots)
             if band.start_s <= t * slot_s and (t + 1) * slot_s <= band.end_s]
    assert cells == held
    assert rf.slot_times(3, 0.5).tolist() == [0.5, 1.0, 1.5]        # what a slot leaves
    assert rf.state_times(3, 0.5).tolist() == [0.0, 0.5, 1.0]       # the state at its start


def test_the_drawn_figure_puts_bands_and_markers_where_they_are(periodic_run):
    """On every panel a band over [30, 38) and [45, 60) and a line at 12 s, each with its label;
    the takeoff event in the title; the periodic scheme's sensings of slots 0, 7, 14, ... as
    markers in the middle of their slots, 0.5, 7.5, 14.5, ... s; E[MSE] after slot 0 at 1 s."""
    out, sc, traces = periodic_run
    fig = rf.figure(rf.load(out))
    axes = fig.axes[:3]
    for ax in axes:
        spans = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax.patches)
        assert spans == [(30.0, 38.0), (45.0, 60.0)], spans
        instants = [ln.get_xdata()[0] for ln in ax.lines if ln.get_label().startswith("_")
                    and len(set(ln.get_xdata())) == 1]
        assert instants == [12.0]
        labels = [t.get_text().strip() for t in ax.texts]
        assert labels == ["command_outage UAV_A 4", "sensing_loss UAV_B 2",
                          "gcs_mode UAV_A 3 (LOITER)"]
    assert "gcs_mode UAV_A 1 (LOITER) at 5 s" in fig.get_suptitle()
    sensed = np.concatenate([c.get_offsets()[:, 0] for c in axes[1].collections
                             if isinstance(c, PathCollection)])
    assert sorted(set(sensed.tolist())) == [0.5 + 7 * k for k in range(9)]
    starts = [seg[0, 0] for c in axes[0].collections for seg in c.get_segments()] + \
        [ln.get_xdata()[0] for ln in axes[0].lines if ln.get_label().startswith("UE ")]
    assert len(starts) == 15 and set(starts) == {1.0}     # every UE's E[MSE] from 1 s on
    assert axes[2].get_ylabel() == "|Δq| (m)"                # the truth, in a batch run
    (line,) = [ln for ln in axes[2].lines if ln.get_label().startswith("UAV_A 1 ")]
    assert line.get_xdata()[:2].tolist() == [1.0, 2.0]       # after slot t: at its end


# ---- sensing outcomes and binning -----------------------------------------------------------
def test_outcomes_of_a_slot():
    phi = np.array([[1, 1, 1, 0, 0, 1]], bool).T
    success = np.array([[1, 0, 0, 0, 0, 0]], bool).T
    blocked = np.array([[0, 0, 1, 1, 0, 0]], bool).T
    assert rf.outcomes(phi, success, blocked)[:, 0].tolist() == [
        rf.SENSED, rf.FADED, rf.FAILED_BLOCKED, rf.LINK_BLOCKED, rf.NOTHING, rf.FADED]


def test_binning_keeps_the_largest_value_and_every_failure():
    """A bin shows its maximum (never a mean that hides an exceedance) and, in the raster, a
    failure while blocked over anything, a sensed bin with its share lost to fading."""
    assert rf.bin_max(np.array([1.0, 5, 2, 7, 3]), 2).tolist() == [5, 7, 3]
    assert rf.bin_mean(np.array([1.0, 2, 3, 4, 5]), 2).tolist() == [1.5, 3.5, 5.0]
    S, F, B, L, N = rf.SENSED, rf.FADED, rf.FAILED_BLOCKED, rf.LINK_BLOCKED, rf.NOTHING
    cat = np.array([[S, F, S, S, L, N, B, S, L, N, N, N, N]], np.int8).T
    shows, share = rf.bin_outcomes(cat, 4)
    assert shows[:, 0].tolist() == [S, B, L, N]
    assert share[:, 0].tolist() == [0.25, 0.0, 0.0, 0.0]
    assert rf.bin_size(rf.MAX_COLUMNS) == 1 and rf.bin_size(100_000) == 84


def test_a_long_run_is_binned_and_drawn_in_seconds(paper, tmp_path):
    """10^5 slots (synthetic traces): every line has at most MAX_COLUMNS points, a UE over
    MSE_req in a single slot is still over in the figure, and drawing takes seconds."""
    w = World.build(paper)
    n, rng = 100_000, np.random.default_rng(1)
    phi = rng.random((n, w.n_uav)) < 0.15
    traces = {"phi": phi, "success": phi & (rng.random(phi.shape) < 0.95),
              "blocked": np.zeros_like(phi), "exp_mse": rng.uniform(1, 60, (n, w.n_ue)),
              "ils_err": rng.uniform(0, 9, (n, w.n_ue)), "x": rng.normal(0, 3, (n, w.n_uav, 6))}
    traces["exp_mse"][77_777, 4] = 150.0                  # one UE-slot over MSE_req = 100
    t0 = time.perf_counter()
    path = rf.draw(tmp_path, scenario=with_events(paper), traces=traces)
    took = time.perf_counter() - t0
    assert png_size(path)[0] > 0
    fig = rf.figure(rf.Run(paper, traces))
    mse = fig.axes[0]
    (ue5,) = [ln for ln in mse.lines if ln.get_label().startswith("UE 5 ")]
    assert len(ue5.get_xdata()) <= rf.MAX_COLUMNS and ue5.get_ydata().max() == 150.0
    assert all(len(ln.get_xdata()) <= rf.MAX_COLUMNS for ax in fig.axes for ln in ax.lines
               if ln.get_label() and not ln.get_label().startswith("MSE_req"))
    (cells,) = fig.axes[1].images                         # 1191 columns of 84 slots from 0 s
    assert list(cells.get_extent()[:2]) == [0.0, 1191 * 84.0] and cells.get_array().shape[1] == 1191
    assert took < 15, f"{took:.1f} s"                     # about 1.5 s on the 2-core machine


def test_a_sil_record_shows_the_referees_position_errors(periodic_run, tmp_path):
    """A SIL record holds no state truth but the evaluator's true position errors (pos_err):
    panel (c) draws those, a vehicle's peak in its legend; a record without them (older runs)
    falls back to the UEs' ILS errors. And the CC's intervals out of control, on the mission
    clock like the events, hatched on the vehicle's row: [23, 25) for UAV_A 6 (row 2 from the
    bottom of 8), an open one to the run's end, one of the flight phase cut at 0."""
    out, sc, traces = periodic_run
    no_truth = {k: v for k, v in traces.items() if k != "x"}
    panel = rf.figure(rf.Run(sc, no_truth, {"scheme": "periodic"})).axes[2]
    assert panel.get_ylabel() == "|Δq| (m)"
    peak = traces["pos_err"].max(axis=0)
    j = int(np.argmax(peak))
    assert any(ln.get_label() == f"UAV_A {j + 1} (max {peak[j]:.1f} m)" for ln in panel.lines)
    no_truth = {k: v for k, v in no_truth.items() if k != "pos_err"}
    fleet = {"per_vehicle": {"6": {"out_of_control": [[23.0, 25.0]]},
                             "2": {"out_of_control": [[-3.0, 1.5], [50.0, None]]},
                             "1": {"out_of_control": []}}}
    metrics = {"scheme": "periodic", "seed": 2, "sil": {"mode": "lockstep", "fleet": fleet}}
    assert rf.out_of_control(metrics, 60.0) == {6: [(23.0, 25.0)], 2: [(0.0, 1.5), (50.0, 60.0)]}
    assert rf.out_of_control({"scheme": "proposed"}, 60.0) == {}
    fig = rf.figure(rf.Run(sc, no_truth, metrics))
    assert fig.axes[2].get_ylabel() == "ILS error (m)"
    assert "[SIL, lockstep]" in fig.get_suptitle()
    hatched = [c for c in fig.axes[1].collections if c.get_hatch()]
    boxes = sorted((float(p.vertices[:, 0].min()), float(p.vertices[:, 0].max()),
                    float(p.vertices[:, 1].min() + p.vertices[:, 1].max()) / 2)
                   for c in hatched for p in c.get_paths())
    assert boxes == [(0.0, 1.5, 6.0), (23.0, 25.0, 2.0), (50.0, 60.0, 6.0)]
    assert "out of control: UAV_A 2 11.5 s, UAV_A 6 2 s" in fig.axes[1].get_title(loc="left")


# ---- the command line -----------------------------------------------------------------------
def test_a_figure_that_fails_keeps_the_run_and_its_exit_code(tmp_path, monkeypatch, capsys):
    def broken(*_a, **_k):
        raise RuntimeError("no room on the canvas")
    monkeypatch.setattr(rf, "draw", broken)
    rc = cli.main(["sim", "configs/paper.yaml", "--slots", "5", "--out", str(tmp_path), "--json"])
    assert rc == 0
    assert {"metrics.json", "traces.npz", "config.yaml"} <= {p.name for p in tmp_path.iterdir()}
    assert not (tmp_path / "run.png").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"scc: warning: {tmp_path / 'run.png'} not drawn: no room on the canvas"]


def test_plot_redraws_a_run(periodic_run, tmp_path, capsys):
    out, _, _ = periodic_run
    assert cli.main(["plot", str(out), "--out", str(tmp_path / "again.png")]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "again.png")
    assert png_size(tmp_path / "again.png")[0] > 0


@pytest.mark.parametrize("case,needle", [
    ("missing", "no such run directory"),
    ("empty", "config.yaml: no such file"),
    ("no traces", "traces.npz: no such file"),
    ("garbage traces", "traces.npz: not a NumPy .npz archive"),
    ("foreign traces", "traces.npz: no trace 'success'"),
    ("short traces", "traces.npz: trace 'exp_mse' has shape (60, 3)"),
    ("bad config", "config.yaml: not valid YAML"),
])
def test_plot_of_a_non_run_exits_2_with_one_line(periodic_run, tmp_path, case, needle, capsys):
    out, _, traces = periodic_run
    run = tmp_path / "run"
    if case != "missing":
        run.mkdir()
    if case not in ("missing", "empty"):
        (run / "config.yaml").write_text((out / "config.yaml").read_text())
    if case == "garbage traces":
        (run / "traces.npz").write_bytes(b"not an archive")
    if case == "foreign traces":
        np.savez(run / "traces.npz", phi=traces["phi"])
    if case == "short traces":
        np.savez(run / "traces.npz", **{**traces, "exp_mse": traces["exp_mse"][:, :3]})
    if case == "bad config":
        (run / "config.yaml").write_text("geometry: [unclosed\n")
    assert cli.main(["plot", str(run)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], captured.err
    assert captured.out == "" and not (run / "run.png").exists()


def test_plot_on_the_console_names_the_file_without_a_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "scc.cli", "plot", str(tmp_path)], cwd=ROOT,
                       text=True, capture_output=True, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == f"scc: error: {tmp_path / 'config.yaml'}: no such file (not a run directory)\n"

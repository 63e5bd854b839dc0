"""The run record (scc.trace): the CC's row is the batch engine's row, bit for bit; the
checkpoint's row layout, the allocation and slots.jsonl's summary all follow the one table."""
import numpy as np
import pytest

from cc.counters import SilCounters
from cc.slot_round import SlotRound
from scc import engine, trace
from scc.bus import protocol
from scc.cc_core import CcCore
from scc.config import load_scenario, with_scheme
from scc.records import Truth
from scc.slot import vehicle_sense
from scc.world import World
from tests.conftest import CONFIGS


@pytest.fixture(scope="module")
def blocking():
    sc = load_scenario(CONFIGS / "link_blocking.yaml")
    return sc, World.build(sc)


def test_the_cc_row_is_the_batch_engine_row(blocking):
    """A CcCore fed the engine's channel gains and the reports its vehicles would send (their
    true states and sensor noise) writes, slot by slot, the engine's trace row exactly; the
    blocking fault of UAV_A 7 (20-24 s) is in the rows of slots 19-23 only."""
    sc, w = blocking
    slots = 30
    res = engine.run(sc, slots=slots, traces=True)
    tr = res.traces
    _, sensor, fading, _, _ = engine.RunStreams.for_world(w, sc.seed).take(slots)
    core = CcCore(w)
    truth = Truth.build(w, core.spec.controlled)
    ranges, kin = np.zeros((w.n_uav, 3)), np.zeros((w.n_uav, 4))
    for t in range(slots):
        core.plan(t, fading[t])
        for j in range(w.n_uav):
            vehicle_sense(tr["x"][t, j], truth.hps[j], truth.tri_beacons[j], truth.sigma_d,
                          truth.sigma_v, truth.sigma_a, sensor[t, j], ranges[j], kin[j])
        core.close(tr["success"][t], ranges, kin)
        row = core.trace_row()
        assert tuple(row) == trace.CC_ROW
        for key, value in row.items():
            assert value.dtype == tr[key].dtype, key
            np.testing.assert_array_equal(value, tr[key][t], err_msg=f"{key}, slot {t}")
    blocked = np.zeros((slots, w.n_uav), bool)
    blocked[19:24, 6] = True
    np.testing.assert_array_equal(tr["blocked"], blocked)
    assert tr["phi"][19:24, 6].any() and not tr["success"][19:24, 6].any()


def test_engine_traces_hold_every_field_of_the_table(paper, paper_world):
    w = paper_world
    tr = engine.run(paper, slots=30, traces=True).traces
    assert tuple(tr) == trace.ALL
    assert {k: (v.shape, v.dtype) for k, v in tr.items()} == {
        "phi": ((30, 8), np.bool_), "success": ((30, 8), np.bool_), "blocked": ((30, 8), np.bool_),
        "symbols": ((30, 8), np.float64), "kappa": ((30, 8), np.float64),
        "gamma": ((30, 8), np.float64), "x": ((30, 8, 6), np.float64),
        "u": ((30, 8, 2), np.float64), "qc_diag": ((30, 8, 2), np.float64),
        "qo_diag": ((30, 8, 2), np.float64), "exp_mse": ((30, 15), np.float64),
        "ils_err": ((30, 15), np.float64), "pos_err": ((30, 8), np.float64)}
    assert (w.n_uav, w.n_beacon, w.n_ue) == (8, 8, 15)
    assert not tr["x"][0].any() and tr["x"][1].any()      # at rest at the HPs, then moving
    assert (tr["ils_err"] > 0).all()
    # the true position error after slot s is the distance of the state at the start of s + 1
    np.testing.assert_allclose(tr["pos_err"][:-1], np.hypot(tr["x"][1:, :, 0], tr["x"][1:, :, 1]),
                               rtol=1e-12, atol=0)
    assert tr["symbols"][tr["phi"]].min() > 0 and not tr["symbols"][~tr["phi"]].any()


def test_the_checkpoint_row_layout_is_the_table_s(paper_world):
    """cc.checkpoint.RowLayout of a CC row is trace.row_layout (what the CC's checkpointed
    rows are laid out by): 11 values per UAV_A, one per UAV_B and one per UE."""
    from cc.checkpoint import RowLayout
    w = paper_world
    core = CcCore(w)
    core.plan(0, np.ones(w.n_beacon))
    core.close(np.zeros(w.n_uav, bool), np.zeros((w.n_uav, 3)), np.zeros((w.n_uav, 4)))
    layout = RowLayout(trace.row_layout(w))
    assert RowLayout.of(core.trace_row()) == layout
    assert layout.width == 11 * 8 + 8 + 15
    assert [k for k, _, _ in layout.fields] == [k for k in trace.ALL
                                                if k not in ("x", "ils_err", "pos_err")]
    row = core.trace_row()
    back = layout.unflatten(layout.flatten(row))
    for key in row:
        assert back[key].dtype == row[key].dtype
        np.testing.assert_array_equal(back[key], row[key])


def test_field_lists_by_origin():
    assert trace.RUN_RECORD == tuple(k for k in trace.ALL if k != "x")
    assert "x" not in trace.SERIES and "kappa" not in trace.SERIES
    assert set(trace.SERIES) >= {"phi", "success", "blocked", "exp_mse", "ils_err"}
    assert trace.Traces._fields == ("on",) + trace.ALL
    alloc = trace.allocate(3, World.build(load_scenario(CONFIGS / "paper.yaml")), trace.CC_ROW)
    assert tuple(alloc) == trace.CC_ROW and alloc["gamma"].shape == (3, 8)


def test_slot_summary_is_one_based_and_names_the_failing_ues():
    row = {"phi": np.array([True, False, True]), "success": np.array([True, False, False]),
           "symbols": np.array([100.5, 0.0, 250.0]), "exp_mse": np.array([1.0, 150.0, 100.0]),
           "u": np.array([[0.5, -0.25], [0.0, 0.0], [1.0, 2.0]])}
    line = trace.slot_summary(4, row, mse_req=100.0)
    assert line == {"slot": 4, "scheduled": [1, 3], "succeeded": [1], "symbols": 350.5,
                    "max_expected_mse": 150.0, "failing_ues": [2],
                    "u": [[0.5, -0.25], [0.0, 0.0], [1.0, 2.0]]}
    assert tuple(line) == trace.SUMMARY_KEYS


def test_the_row_holds_the_slot_s_plan_and_close(paper_world):
    """Each field of the row is the number of the plan or close it names: symbols the sum of
    the three links' theta (eq. 40), qc/qo the diagonals of Q^(c|o) (not swapped), u the command."""
    w = paper_world
    core = CcCore(w, "continuous")                     # every UAV_A scheduled: theta > 0
    pl = core.plan(0, np.linspace(0.5, 2.0, w.n_beacon))
    cl = core.close(np.arange(w.n_uav) % 2 == 0, np.full((w.n_uav, 3), 2000.0),
                    np.zeros((w.n_uav, 4)))
    row = core.trace_row()
    np.testing.assert_array_equal(row["symbols"], pl.theta[:, 0] + pl.theta[:, 1] + pl.theta[:, 2])
    np.testing.assert_array_equal(row["qc_diag"], pl.qc[:, [0, 1], [0, 1]])
    np.testing.assert_array_equal(row["qo_diag"], pl.qo[:, [0, 1], [0, 1]])
    assert not np.array_equal(row["qc_diag"], row["qo_diag"])      # a swap would show
    np.testing.assert_array_equal(row["success"], np.arange(w.n_uav) % 2 == 0)
    np.testing.assert_array_equal(row["phi"], np.ones(w.n_uav, bool))
    for key in ("kappa", "gamma", "exp_mse"):
        np.testing.assert_array_equal(row[key], getattr(pl, key))
    np.testing.assert_array_equal(row["u"], cl.u)
    assert not row["blocked"].any()


def test_symbols_are_the_allocated_blocklengths_summed_independently(blocking):
    """The symbols a run reports are the blocklengths the CC allocated, summed here from the
    allocations it sends the radio (link/alloc, decoded as the radio decodes them) with numpy:
    not by the tally's own sum, which the SIL and the batch engine share (comparing the two
    cannot see it count a link twice). Per UAV_A (the tally, metrics' per_uav), per slot (the
    trace row, slots.jsonl's summary) and the run's rate (symbols / UAV_A / s, eq. 40)."""
    sc, w = blocking
    slots = 30
    tr = engine.run(sc, slots=slots, traces=True).traces
    _, sensor, fading, _, _ = engine.RunStreams.for_world(w, sc.seed).take(slots)
    core = CcCore(w)
    rnd = SlotRound(core, SilCounters())
    truth = Truth.build(w, core.spec.controlled)
    ranges, kin = np.zeros((w.n_uav, 3)), np.zeros((w.n_uav, 4))
    spent = np.zeros((slots, w.n_uav))
    for t in range(slots):
        sent = rnd.plan(t, fading[t], t * 1000, {j: j for j in range(1, w.n_uav + 1)})
        alloc = protocol.Alloc.decode(sent.alloc.encode(), "link/alloc", w.n_uav,
                                      sc.radio.max_blocklength_symbols)
        for j, _, theta in alloc.links:
            spent[t, j - 1] += theta
        for j in range(w.n_uav):
            vehicle_sense(tr["x"][t, j], truth.hps[j], truth.tri_beacons[j], truth.sigma_d,
                          truth.sigma_v, truth.sigma_a, sensor[t, j], ranges[j], kin[j])
        core.close(tr["success"][t], ranges, kin)
        row = core.trace_row()
        np.testing.assert_allclose(row["symbols"], spent[t], rtol=1e-12, err_msg=f"slot {t}")
        assert trace.slot_summary(t, row, 1.0)["symbols"] == pytest.approx(spent[t].sum(), rel=1e-12)
    assert (spent > 0).sum() > 10                       # a run that allocates
    np.testing.assert_allclose(core.tally.symbols, spent.sum(axis=0), rtol=1e-12)
    m = core.metrics(slots, sc.seed)
    duration = slots * sc.dynamics.slot_s
    assert m["symbols_rate"] == pytest.approx(spent.sum() / duration / w.n_uav, rel=1e-12)
    assert [u["symbols_rate"] for u in m["per_uav"]] == pytest.approx(spent.sum(axis=0) / duration,
                                                                       rel=1e-12)


def test_service_failure_rate_is_a_hand_count_over_ue_slots(blocking):
    """docs (README, "Service failure"): a UE-slot whose expected MSE (eq. 38) exceeds MSE_req;
    the rate is failed UE-slots over slots x M (every UE of every slot), per UE over the slots.
    Counted here by hand from the traces of a run that has failures (periodic under blocking)."""
    sc, _ = blocking
    sc = with_scheme(sc, "periodic")
    slots = 30
    res = engine.run(sc, slots=slots, traces=True)
    exp_mse = res.traces["exp_mse"]
    m_ue = exp_mse.shape[1]
    failed = [[exp_mse[t, m] > sc.positioning.mse_req_m2 for t in range(slots)] for m in range(m_ue)]
    per_ue = [sum(column) / slots for column in failed]
    total = sum(sum(column) for column in failed)
    assert 0 < total < slots * m_ue and m_ue != sc.n_uav       # some fail, not all; M != N_A
    assert res.metrics["service_failure_rate"] == pytest.approx(total / (slots * m_ue), rel=1e-12)
    assert res.metrics["service_failure_rate_per_ue"] == pytest.approx(per_ue, rel=1e-12)

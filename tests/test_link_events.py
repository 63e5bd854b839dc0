"""Timed link events: their windows, the Gilbert-Elliott chain against its stationary values,
the factors the radio and the batch engine share, the radio's command links, the refusals."""
from __future__ import annotations

import numpy as np
import pytest

from link_emulator.emulator import LinkModel
from scc import engine
from scc.config import ConfigError, load_scenario
from scc.events import Event
from scc.link_faults import CommandFaults, SensingFaults, burst_stream
from scc.models.burst import GilbertElliott
from scc.world import World
from tests.conftest import CONFIGS


def scenario(events: list[dict], *extra: str, config: str = "paper.yaml"):
    sets = [f"events={events!r}".replace("'", '"'), *extra]
    return load_scenario(CONFIGS / config, sets)


def runs(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
    return list(edges[1::2] - edges[::2])


# --- windows ---------------------------------------------------------------------------------
@pytest.mark.parametrize("slot_s, at, dur, first, stop", [
    (1.0, 30, 8, 30, 38),          # reports at 30 .. 37 s: 8 slots, not 9 (half-open) nor 7
    (0.5, 30, 8, 60, 76),          # t 0.5 in [30, 38)
    (1.0, 30.5, 2, 31, 33),        # 31 and 32 s are in [30.5, 32.5)
])
def test_a_sensing_event_covers_the_slots_whose_reports_cross_in_its_window(slot_s, at, dur, first, stop):
    sc = scenario([{"at_s": at, "duration_s": dur, "sensing_block": {"uav": 2}}],
                  f"dynamics.slot_s={slot_s}", "slots=200")
    blocked = SensingFaults(World.build(sc)).blocked(0, 200)
    assert np.flatnonzero(blocked[:, 1]).tolist() == list(range(first, stop))
    assert not blocked[:, [0, 2, 3, 4, 5, 6, 7]].any()


def test_an_event_without_duration_lasts_to_the_end_of_the_run():
    sc = scenario([{"at_s": 10, "sensing_block": {"uav": 1}}])
    blocked = SensingFaults(World.build(sc)).blocked(0, 5000)   # even past the scenario's slots
    assert np.flatnonzero(blocked[:, 0])[0] == 10 and blocked[10:, 0].all()


# --- what each sensing event does to keep ----------------------------------------------------
def test_a_beacon_event_acts_on_the_parts_ranging_to_that_beacon_only():
    sc = scenario([{"at_s": 1, "duration_s": 5, "beacon_silent": {"beacon": 2}}])
    w = World.build(sc)
    keep = SensingFaults(w).keep(0, 10)
    hit = w.triples == 1                                       # UAV_B 2 is index 1
    assert hit.sum() == 4                                      # UAV_A 3, 5, 6, 7 range to it
    assert (keep[1:6][:, hit] == 0).all() and (keep[1:6][:, ~hit] == 1).all()
    assert (keep[0] == 1).all() and (keep[6:] == 1).all()


def test_losses_multiply_with_the_forced_loss():
    sc = scenario([{"at_s": 1, "duration_s": 3, "sensing_loss": {"uav": 5, "probability": 0.3}}],
                  "faults.forced_loss_rate=0.1")
    keep = SensingFaults(World.build(sc)).keep(0, 6)          # reports at 1, 2, 3 s: t = 1, 2, 3
    assert keep[0, 4, 0] == 0.9 and keep[4, 4, 2] == 0.9            # outside: exactly 1 - forced
    assert keep[1:4, 4] == pytest.approx(np.full((3, 3), 0.9 * 0.7)) and keep[1, 3, 0] == 0.9


def test_keep_is_the_same_whatever_the_chunks():
    sc = scenario([{"at_s": 3, "duration_s": 400, "burst_loss": {"uav": 1, "p": 0.3, "r": 0.2}}],
                  "slots=500")
    w = World.build(sc)
    whole = SensingFaults(w, seed=9).keep(0, 500)
    parts = SensingFaults(w, seed=9)
    pieces = np.concatenate([parts.keep(t, 97) for t in range(0, 485, 97)] + [parts.keep(485, 15)])
    np.testing.assert_array_equal(whole, pieces)
    assert set(np.unique(whole[:, 0])) == {0.0, 1.0}           # k = 1, h = 0: Gilbert's model


# --- Gilbert-Elliott against its stationary values -------------------------------------------
def test_gilbert_elliott_bad_share_and_burst_lengths_match_the_chain():
    p, r, n = 0.1, 0.25, 200_000
    bad = GilbertElliott(p, r, burst_stream(4, 0)).bad(0, n)
    pi_b = p / (p + r)                                         # 0.2857
    # the bad share's standard error with positive correlation: sqrt(pi(1-pi)/n * (2 - p - r)/(p + r))
    se = np.sqrt(pi_b * (1 - pi_b) / n * (2 - p - r) / (p + r))
    assert abs(bad.mean() - pi_b) < 4 * se
    bursts = runs(bad)
    assert np.mean(bursts) == pytest.approx(1 / r, rel=0.03)   # geometric, mean 1 / r = 4
    gaps = runs(~bad)
    assert np.mean(gaps) == pytest.approx(1 / p, rel=0.04)     # mean stay in G: 1 / p = 10
    assert not bad[0]                                          # the chain starts in G


def test_measured_loss_of_a_burst_link_in_the_batch_engine_is_the_stationary_loss():
    """The continuous scheme senses every UAV_A every slot: inside a burst_loss window with
    k = 0.9, h = 0.2 the success rate of UAV_A 3 divided by the one outside is the chain's
    (k^3 (1 - pi) + h^3 pi) / 1 within the Monte-Carlo error."""
    p, r, k, h = 0.2, 0.3, 0.9, 0.2
    ev = {"at_s": 1, "duration_s": 19_000, "burst_loss": {"uav": 3, "p": p, "r": r, "k": k, "h": h}}
    sc = scenario([ev], "slots=20000", "scheme.name=continuous")
    tr = engine.run(sc, traces=True).traces
    inside, outside = tr["success"][1:19_001, 2], tr["success"][19_001:, 2]
    pi_b = p / (p + r)
    ratio = inside.mean() / outside.mean()
    want = k ** 3 * (1 - pi_b) + h ** 3 * pi_b
    assert ratio == pytest.approx(want, abs=0.04)
    assert want < 0.5                                          # far from 1: a missed factor shows


# --- the batch engine, the radio and the SIL share them ---------------------------------------
def test_the_radio_judges_report_parts_with_the_engines_factors():
    sc = scenario([{"at_s": 2, "duration_s": 20, "burst_loss": {"beacon": 3, "p": 0.4, "r": 0.4,
                                                                 "k": 0.8, "h": 0.1}}])
    w = World.build(sc)
    model, keep = LinkModel(w, 5), SensingFaults(w, 5).keep(0, 30)
    for t in range(30):
        model.start_slot(t)
        np.testing.assert_array_equal(model.keep, keep[t])


def test_events_equal_to_the_old_faults_give_the_same_run():
    legacy = load_scenario(CONFIGS / "link_blocking.yaml")
    events = load_scenario(CONFIGS.parent / "scenarios" / "paper_link_blocking.yaml")
    a, b = engine.run(legacy, traces=True).traces, engine.run(events, traces=True).traces
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert a["blocked"].sum() == 21


# --- command links in the radio ----------------------------------------------------------------
def test_a_command_outage_drops_the_datagrams_of_its_window_and_no_other():
    sc = scenario([{"at_s": 20, "duration_s": 6, "command_outage": {"uav": 3}}])
    model = LinkModel(World.build(sc), 1)
    model.start_slot(0)
    passed = {}
    for tenth in range(150, 300):
        model.time_s = tenth / 10
        passed[tenth] = (model.command(2), model.command(3))
    assert [t for t, (j3, _) in passed.items() if not j3] == list(range(200, 260))
    assert all(j4 for _, j4 in passed.values())                # UAV_A 4 untouched
    assert model.counts["command_dropped_event"] == 60
    model.time_s = None                                        # the flight phase: no event acts
    assert model.command(2)


def test_a_blackout_blocks_reports_commands_and_telemetry_in_its_window_only():
    sc = scenario([{"at_s": 30, "duration_s": 2, "radio_blackout": {}}])
    w = World.build(sc)
    blocked = SensingFaults(w).blocked(0, 60)
    assert np.flatnonzero(blocked.all(axis=1)).tolist() == [30, 31] and blocked.sum() == 16
    model = LinkModel(w, 1)
    for time_s, crosses in ((29.9, True), (30.0, False), (31.9, False), (32.0, True)):
        model.time_s = time_s
        assert model.telemetry_crosses() == crosses and model.command(0) == crosses


def test_command_loss_probability_is_measured():
    sc = scenario([{"at_s": 0, "command_loss": {"uav": 1, "probability": 0.3}}])
    faults = CommandFaults(World.build(sc), 1)
    assert faults.keep(1, 5.0) == pytest.approx(0.7) and faults.keep(2, 5.0) == 1.0
    model = LinkModel(World.build(sc), 1)
    model.time_s = 5.0
    lost = sum(not model.command(0) for _ in range(20_000)) / 20_000
    assert lost == pytest.approx(0.3, abs=4 * np.sqrt(0.21 / 20_000))


def test_a_latency_event_delays_by_its_latency_and_jitter():
    sc = scenario([{"at_s": 10, "duration_s": 5, "command_latency": {"uav": 2, "latency_ms": 300,
                                                                       "jitter_ms": 100}}])
    model = LinkModel(World.build(sc), 1)
    model.time_s = 12.0
    delays = np.array([model.latency_s(2) for _ in range(2000)])
    assert 0.2 <= delays.min() < 0.21 and 0.39 < delays.max() <= 0.4
    assert delays.mean() == pytest.approx(0.3, abs=0.005)
    assert model.latency_s(1) == 0.0
    model.time_s = 15.0
    assert model.latency_s(2) == 0.0


# --- refusals ------------------------------------------------------------------------------------
def test_the_batch_engine_refuses_what_it_does_not_model():
    sc = scenario([{"at_s": 5, "duration_s": 1, "sensing_block": {"uav": 1}},
                   {"at_s": 5, "duration_s": 1, "command_outage": {"uav": 1}}])
    with pytest.raises(ConfigError, match=r"events\[1\] command_outage: the batch engine"):
        engine.run(sc)


@pytest.mark.parametrize("event, message", [
    ({"at_s": 1, "during": "takeoff", "sensing_block": {"uav": 1}}, "during: takeoff is for vehicle events"),
    ({"at_s": 1, "burst_loss": {"link": "command", "beacon": 1, "p": 0.1, "r": 0.1}}, "name its uav"),
    ({"at_s": 1, "sensing_loss": {"uav": 1, "probability": 1.5}}, "probability"),
    ({"at_s": 1, "burst_loss": {"uav": 1, "p": 0.0, "r": 0.1}}, "p"),
    ({"at_s": 1, "sensing_block": {"beacon": 9}}, "UAV_B 9 does not exist"),
    ({"at_s": 60, "sensing_block": {"uav": 1}}, "events[0].at_s: 60 s is outside the run (60 s)"),
    ({"at_s": 1, "vehicle_crash": {"uav": 1}, "duration_s": 3}, "a vehicle_crash happens at at_s and has no duration"),
    ({"at_s": 1, "gcs_mode": {"uav": 1, "mode": "LOITER"}, "duration_s": 3}, "a gcs_mode happens at at_s"),
])
def test_bad_events_name_the_event_and_field(event, message):
    with pytest.raises(ConfigError, match="events") as err:
        scenario([event])
    assert message in str(err.value) and "\n" not in str(err.value)


def test_stationary_values_of_the_schema():
    ev = Event.model_validate({"at_s": 0, "burst_loss": {"uav": 1, "p": 0.1, "r": 0.4, "k": 0.9, "h": 0.3}})
    b = ev.burst_loss
    assert b.stationary_bad == pytest.approx(0.2) and b.mean_burst_slots == pytest.approx(2.5)
    assert b.stationary_loss == pytest.approx(0.1 * 0.8 + 0.7 * 0.2)

"""Lockstep's slot steps without processes: the two codecs (CC -> radio, radio -> vehicle), the
radio's split of a slot's steps into each vehicle's share (same draws, same order as tick by
tick), and the CC's per-slot checkpoint swapped in without a rename over a file."""
from __future__ import annotations

import struct

import numpy as np
import pytest

from cc import checkpoint
from link_emulator.radio import vehicle_shares
from link_emulator.emulator import LinkModel
from scc.config import load_scenario
from scc.bus import protocol
from scc.bus import lockstep
from scc.world import World
from tests.conftest import CONFIGS

A, B, C = b"\xfd" + bytes(20), b"\xfd" + bytes(range(30)), b"\xfd\x07"


def _steps() -> lockstep.SlotSteps:
    return lockstep.SlotSteps(7, ((0, ((1, A, None), (2, B, None))), (1, ((2, C, None),)),
                                  (2, ()), (3, ((1, C, None), (1, A, None)))))


def test_slot_steps_round_trip_and_malformed_shapes_refused():
    steps = _steps()
    data = steps.encode()
    assert data[:1] == b"S"
    assert lockstep.decode_clock(data, "k", 2) == steps
    assert lockstep.decode_clock(protocol.Tick(7, 0).encode(), "k", 2) == protocol.Tick(7, 0)
    head = struct.pack("<cqH", b"S", 7, 1)
    bad = {
        "vehicle past the fleet": (lambda: lockstep.SlotSteps.decode(data, "k", 1), "UAV_A 2"),
        "truncated": (lambda: lockstep.SlotSteps.decode(data[:-1], "k", 2), "left"),
        "trailing byte": (lambda: lockstep.SlotSteps.decode(data + b"\x00", "k", 2), "after the last step"),
        "subs not increasing": (lambda: lockstep.SlotSteps.decode(
            head[:-2] + struct.pack("<H", 2) + struct.pack("<HI", 3, 0) * 2, "k", 2), "sub 3 after 3"),
        "step past the end": (lambda: lockstep.SlotSteps.decode(
            head + struct.pack("<HI", 1, 50), "k", 2), "50 bytes"),
        "negative slot": (lambda: lockstep.SlotSteps.decode(struct.pack("<cqH", b"S", -1, 0), "k", 2), "slot"),
    }
    for what, (decode, match) in bad.items():
        with pytest.raises(protocol.ProtocolError, match=match):
            decode()


def test_vehicle_steps_round_trip_and_malformed_shapes_refused():
    share = lockstep.VehicleSteps(7, (A, 1, 2, C, 3))
    data = share.encode()
    assert lockstep.VehicleSteps.decode(data, "k") == share
    assert data[:8] == struct.pack("<q", 7) and data[8:13] == struct.pack("<BI", 1, len(A))
    slot = struct.pack("<q", 7)
    bad = {
        "short": (slot[:4], "4 bytes"),
        "kind 2": (slot + struct.pack("<BI", 2, 1), "kind 2"),
        "tick going back": (slot + struct.pack("<BI", 0, 3) + struct.pack("<BI", 0, 2), "sub-tick 2 after 3"),
        "tick 0": (slot + struct.pack("<BI", 0, 0), "sub-tick 0"),
        "empty datagram": (slot + struct.pack("<BI", 1, 0), "0 bytes"),
        "datagram past the end": (slot + struct.pack("<BI", 1, 9) + b"x", "9 bytes, 1 left"),
        "truncated header": (slot + b"\x01\x00", "truncated item header"),
    }
    for what, (raw, match) in bad.items():
        with pytest.raises(protocol.ProtocolError, match=match):
            lockstep.VehicleSteps.decode(raw, what)


def test_each_vehicle_gets_its_ticks_and_the_datagrams_that_crossed_its_link_in_order():
    judged = []

    def crossed(j, att, sub):
        judged.append((j, att))
        return not (j == 1 and len(judged) == 4)       # the 4th datagram (vehicle 1's C) is lost

    shares = vehicle_shares(_steps(), 3, crossed)
    assert [j for j, _ in judged] == [1, 2, 2, 1, 1]   # every datagram judged once, in the CC's order
    assert shares[1] == lockstep.VehicleSteps(7, (A, 1, 2, 3, A))
    assert shares[2] == lockstep.VehicleSteps(7, (B, 1, C, 2, 3))
    assert shares[3] == lockstep.VehicleSteps(7, (1, 2, 3))   # no datagram: the ticks still come


def test_command_loss_draws_are_those_of_the_datagrams_sent_one_by_one():
    w = World.build(load_scenario(CONFIGS / "paper.yaml"))
    bundled, one_by_one = LinkModel(w, 5), LinkModel(w, 5)
    for model in (bundled, one_by_one):
        model.start_slot(0)
        model.control({"command_loss_rate": 0.5})
    entries = [(j, bytes([0xFD, j, n]), None) for n in range(10) for j in (1, 2, 3)]
    steps = lockstep.SlotSteps(0, tuple((sub, tuple(entries[3 * sub:3 * sub + 3])) for sub in range(10)))
    shares = vehicle_shares(steps, w.n_uav, lambda j, att, sub: bundled.command(j - 1))
    for j in (1, 2, 3):
        alone = [f for jj, f, _ in entries if jj == j and one_by_one.command(j - 1)]
        got = [item for item in shares[j].items if isinstance(item, bytes)]
        assert got == alone
        assert 0 < len(got) < 10                            # some lost, some through: a real test
    assert bundled.counts == one_by_one.counts


def test_a_checkpoint_swapped_in_without_fsync_survives_a_crash_between_its_renames(tmp_path):
    path = tmp_path / checkpoint.CHECKPOINT
    checkpoint.write(path, {"xbar": np.zeros(2)}, {"slot": 0})             # durable
    checkpoint.write(path, {"xbar": np.ones(2)}, {"slot": 1}, durable=False)
    checkpoint.write(path, {"xbar": np.full(2, 2.0)}, {"slot": 2}, durable=False)
    assert checkpoint.find(tmp_path) == path
    arrays, meta = checkpoint.read(path)
    assert meta["slot"] == 2 and arrays["xbar"].tolist() == [2.0, 2.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [checkpoint.CHECKPOINT, checkpoint.PREVIOUS]
    # the CC killed after the first rename of the next write: only the previous one is there
    (tmp_path / checkpoint.PREVIOUS).unlink()
    path.rename(tmp_path / checkpoint.PREVIOUS)
    found = checkpoint.find(tmp_path)
    assert found == tmp_path / checkpoint.PREVIOUS and checkpoint.read(found)[1]["slot"] == 2
    found.unlink()
    assert checkpoint.find(tmp_path) is None


def test_the_next_slots_channel_drawn_early_is_the_one_its_tick_would_draw():
    w = World.build(load_scenario(CONFIGS / "paper.yaml"))
    early, on_tick = LinkModel(w, 3), LinkModel(w, 3)
    g0 = early.start_slot(0)
    assert on_tick.start_slot(0) == g0
    ahead = early.next_gain().copy()
    assert early.start_slot(0) == g0                     # a repeated slot keeps its own channel
    assert early.counts["slot_repeated"] == 1
    g1 = early.start_slot(1)
    assert g1 == ahead.tolist() == on_tick.start_slot(1)
    assert g1 != g0
    assert early.start_slot(2) == on_tick.start_slot(2)  # and the draws go on in step
